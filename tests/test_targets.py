"""Retrace / Q_opc targets and importance ratios against brute-force and hand-computed references."""

import numpy as np
import pytest
import torch as th

from sb3_acer.targets import (
    LOG_RATIO_CLAMP,
    importance_ratio,
    log_importance_ratio,
    ratio_from_log,
    retrace_and_opc_targets,
    retrace_targets,
    retrace_traces,
)


def _random_inputs(n_steps: int, n_seg: int, seed: int) -> dict[str, np.ndarray]:
    """Random float64 inputs, traces including exact zeros and ones, random episode ends."""
    rng = np.random.default_rng(seed)
    traces = rng.uniform(0.0, 1.0, size=(n_steps, n_seg))
    special = rng.uniform(size=traces.shape)
    traces[special < 0.2] = 0.0
    traces[special > 0.8] = 1.0
    return dict(
        rewards=rng.normal(size=(n_steps, n_seg)),
        next_values=rng.normal(size=(n_steps, n_seg)) * 3.0,
        q_taken=rng.normal(size=(n_steps, n_seg)) * 3.0,
        traces=traces,
        ends=(rng.uniform(size=(n_steps, n_seg)) < 0.25).astype(np.float64),
    )


def _brute_force_retrace(rewards, next_values, q_taken, traces, ends, gamma):
    """
    Forward sum, element by element:
    q_ret[t] = sum_{s=t}^{T-1} gamma^{s-t} C_{t,s} (r_s + gamma nv_s) - sum_{s=t+1}^{T-1} gamma^{s-t} C_{t,s} q_s,
    C_{t,s} = prod_{u=t+1}^{s} c_u (1 - ends_{u-1}), C_{t,t} = 1.
    """
    n_steps, n_seg = rewards.shape
    out = np.zeros((n_steps, n_seg))
    for b in range(n_seg):
        for t in range(n_steps):
            total = 0.0
            for s in range(t, n_steps):
                coef = 1.0
                for u in range(t + 1, s + 1):
                    coef *= traces[u, b] * (1.0 - ends[u - 1, b])
                total += gamma ** (s - t) * coef * (rewards[s, b] + gamma * next_values[s, b])
                if s > t:
                    total -= gamma ** (s - t) * coef * q_taken[s, b]
            out[t, b] = total
    return out


def _call(inputs: dict[str, np.ndarray], gamma: float, **override: np.ndarray) -> np.ndarray:
    args = {**inputs, **override}
    tensors = {key: th.as_tensor(value, dtype=th.float64) for key, value in args.items()}
    return retrace_targets(gamma=gamma, **tensors).numpy()


@pytest.mark.parametrize("n_steps,n_seg", [(1, 1), (1, 4), (2, 3), (5, 1), (7, 6), (20, 3)])
@pytest.mark.parametrize("gamma", [0.0, 0.9, 0.99, 1.0])
def test_retrace_matches_brute_force_forward_sum(n_steps: int, n_seg: int, gamma: float) -> None:
    """Reference: the unrolled forward sum with products of traces, written element by element in float64."""
    for seed in range(3):
        inputs = _random_inputs(n_steps, n_seg, seed=1000 * n_steps + 10 * n_seg + seed)
        expected = _brute_force_retrace(gamma=gamma, **inputs)
        np.testing.assert_allclose(_call(inputs, gamma), expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n_steps, n_seg", [(1, 1), (5, 3), (8, 2)])
def test_retrace_and_opc_targets_match_brute_force_sums(n_steps: int, n_seg: int) -> None:
    """One pass for both targets: Q^ret with the traces, Q^opc with unit traces (eq. 21), each a brute-force sum."""
    inputs = _random_inputs(n_steps, n_seg, seed=n_steps + 10 * n_seg)
    tensors = {key: th.as_tensor(value, dtype=th.float64) for key, value in inputs.items()}
    q_ret, q_opc = retrace_and_opc_targets(gamma=0.95, **tensors)
    assert q_ret.shape == q_opc.shape == (n_steps * n_seg,)
    expected_ret = _brute_force_retrace(**inputs, gamma=0.95)
    expected_opc = _brute_force_retrace(**{**inputs, "traces": np.ones((n_steps, n_seg))}, gamma=0.95)
    np.testing.assert_allclose(q_ret.numpy(), expected_ret.flatten(), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(q_opc.numpy(), expected_opc.flatten(), rtol=1e-10, atol=1e-10)
    if n_steps > 1:  # the traces matter, so the two targets cannot both be right by swapping
        assert not np.allclose(expected_ret, expected_opc)


def test_retrace_hand_computed_tiny_example() -> None:
    """Reference: T=3 worked by hand (gamma 0.5); column 1 without ends, column 2 with an episode end at t=1."""
    inputs = dict(
        rewards=np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]),
        next_values=np.array([[10.0, 10.0], [20.0, 20.0], [30.0, 30.0]]),
        q_taken=np.array([[5.0, 5.0], [6.0, 6.0], [7.0, 7.0]]),
        traces=np.array([[0.9, 0.9], [0.5, 0.5], [1.0, 1.0]]),
        ends=np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0]]),
    )
    # column 0: q2 = 3 + 15 = 18; q1 = 2 + 10 + 0.5 * 1.0 * (18 - 7) = 17.5; q0 = 1 + 5 + 0.5 * 0.5 * (17.5 - 6) = 8.875
    # column 1: q2 = 18; q1 = 12 (episode ended at t=1, no correction); q0 = 6 + 0.5 * 0.5 * (12 - 6) = 7.5
    expected = np.array([[8.875, 7.5], [17.5, 12.0], [18.0, 18.0]])
    np.testing.assert_allclose(_call(inputs, 0.5), expected, rtol=0, atol=1e-12)


def test_q_opc_with_consistent_critic_is_the_n_step_return() -> None:
    """
    Reference: with unit traces (Q_opc, eq. 21) and q_taken[s] = V(x_s) = next_values[s-1], the corrections telescope
    into the n-step return sum_{s=t}^{e} gamma^{s-t} r_s + gamma^{e-t+1} nv_e, with e the first end >= t (or T-1).
    """
    gamma = 0.9
    rng = np.random.default_rng(7)
    for n_steps, n_seg in [(1, 2), (6, 4), (15, 3)]:
        inputs = _random_inputs(n_steps, n_seg, seed=n_steps)
        q_taken = np.empty_like(inputs["rewards"])
        q_taken[1:] = inputs["next_values"][:-1]
        q_taken[0] = rng.normal(size=n_seg)  # q_taken[0] never enters any target
        expected = np.zeros((n_steps, n_seg))
        for b in range(n_seg):
            for t in range(n_steps):
                end = t
                while end < n_steps - 1 and inputs["ends"][end, b] == 0.0:
                    end += 1
                ret = sum(gamma ** (s - t) * inputs["rewards"][s, b] for s in range(t, end + 1))
                expected[t, b] = ret + gamma ** (end - t + 1) * inputs["next_values"][end, b]
        got = _call(inputs, gamma, q_taken=q_taken, traces=np.ones((n_steps, n_seg)))
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_retrace_with_zero_traces_is_the_one_step_target() -> None:
    """Reference: with c = 0 every correction vanishes, q_ret = r + gamma * nv."""
    inputs = _random_inputs(8, 5, seed=3)
    got = _call(inputs, 0.95, traces=np.zeros((8, 5)))
    np.testing.assert_allclose(got, inputs["rewards"] + 0.95 * inputs["next_values"], rtol=0, atol=1e-12)


def test_retrace_targets_carry_no_gradient() -> None:
    """Reference: targets are constants; inputs that require grad must not give the output a graph."""
    inputs = _random_inputs(4, 3, seed=11)
    tensors = {key: th.as_tensor(value, dtype=th.float64).requires_grad_(True) for key, value in inputs.items()}
    # non-leaf inputs too (as in the algorithm, where q_taken comes out of the critic)
    tensors["q_taken"] = tensors["q_taken"] * 2.0
    q_ret = retrace_targets(gamma=0.99, **tensors)
    assert not q_ret.requires_grad
    assert q_ret.grad_fn is None


@pytest.mark.parametrize(
    "shapes",
    [
        {"rewards": (4, 3), "next_values": (4, 2)},
        {"q_taken": (3, 3)},
        {"traces": (4,)},
        {"ends": (4, 3, 1)},
        {"rewards": (12,), "next_values": (12,), "q_taken": (12,), "traces": (12,), "ends": (12,)},
    ],
)
def test_retrace_shape_mismatch_raises(shapes: dict[str, tuple[int, ...]]) -> None:
    """Reference: all inputs must share one (T, B) shape, else ValueError."""
    names = ("rewards", "next_values", "q_taken", "traces", "ends")
    tensors = {name: th.zeros(shapes.get(name, (4, 3))) for name in names}
    with pytest.raises(ValueError):
        retrace_targets(gamma=0.99, **tensors)


@pytest.mark.parametrize("action_dim", [1, 2, 3, 6])
def test_retrace_traces_min_one_root(action_dim: int) -> None:
    """Reference: numpy min(1, rho ** (1/d)) on ratios spanning 0 .. 1e8, including exactly 1."""
    rho = np.array([0.0, 1e-8, 0.01, 0.3, 0.999, 1.0, 1.001, 2.0, 17.0, 1e8])
    with np.errstate(divide="ignore"):
        log_rho = np.log(rho)
    got = retrace_traces(th.as_tensor(log_rho, dtype=th.float64), action_dim).numpy()
    np.testing.assert_allclose(got, np.minimum(1.0, rho ** (1.0 / action_dim)), rtol=1e-12, atol=0)
    if action_dim > 1:  # the root makes traces of small ratios strictly larger than min(1, rho)
        assert got[2] > 0.01


@pytest.mark.parametrize("action_dim", [1, 6, 17])
def test_retrace_traces_have_no_floor_far_below_the_clamp(action_dim: int) -> None:
    """
    Reference: exp(log_rho / d) for log-ratios far below -LOG_RATIO_CLAMP, as the traces of replayed MuJoCo
    segments are: d = 6, log rho = -40 gives exp(-40/6) = 0.0013 (a clamped ratio would give exp(-20/6) = 0.036).
    """
    log_rho = np.array([-21.0, -40.0, -100.0, -400.0])
    got = retrace_traces(th.as_tensor(log_rho, dtype=th.float64), action_dim).numpy()
    np.testing.assert_allclose(got, np.exp(log_rho / action_dim), rtol=1e-12, atol=0)
    assert (got < np.exp(-LOG_RATIO_CLAMP / action_dim)).all()
    # what ACER feeds it: the unclamped log_importance_ratio of log-probabilities 40 nats apart
    log_pi, log_mu = th.tensor([-45.0], dtype=th.float64), th.tensor([-5.0], dtype=th.float64)
    trace = retrace_traces(log_importance_ratio(log_pi, log_mu), action_dim)
    np.testing.assert_allclose(trace.numpy(), np.exp(-40.0 / action_dim), rtol=1e-12)


@pytest.mark.parametrize("action_dim", [0, -1])
def test_retrace_traces_rejects_dim_below_one(action_dim: int) -> None:
    """Reference: d must be >= 1."""
    with pytest.raises(ValueError):
        retrace_traces(th.ones(3), action_dim)


def test_importance_ratio_equals_exp_difference_in_normal_range() -> None:
    """Reference: numpy exp(log pi - log mu) for log-ratios within [-15, 15]."""
    rng = np.random.default_rng(0)
    log_mu = rng.uniform(-10.0, 0.0, size=200)
    log_pi = np.clip(log_mu + rng.uniform(-15.0, 15.0, size=200), -30.0, 0.0)
    got = importance_ratio(th.as_tensor(log_pi), th.as_tensor(log_mu)).numpy()
    np.testing.assert_allclose(got, np.exp(log_pi - log_mu), rtol=1e-12)


def test_importance_ratio_is_finite_for_extreme_log_probs() -> None:
    """Reference: for log-probs like -1e4 vs 0 the ratio stays finite, positive and ordered (no 0 / inf / NaN)."""
    for dtype in (th.float32, th.float64):
        log_pi = th.tensor([-1e4, 0.0, -1e30, 0.0, -3.0], dtype=dtype)
        log_mu = th.tensor([0.0, -1e4, 0.0, -1e30, -3.0], dtype=dtype)
        rho = importance_ratio(log_pi, log_mu)
        assert th.isfinite(rho).all() and (rho > 0).all()
        assert rho[0] < 1e-6 and rho[1] > 1e6
        assert rho[4] == 1.0
        # c / rho and rho / c stay finite as well (the surrogates divide by rho)
        assert th.isfinite(10.0 / rho).all()


def test_ratio_from_log_is_the_clamped_exponential() -> None:
    """Reference: numpy exp(clip(log rho, -20, 20)), inside and far outside the clamp, and the ratio of the pair."""
    log_ratio = np.array([-400.0, -21.0, -20.0, -3.5, 0.0, 2.25, 19.5, 20.0, 55.0])
    got = ratio_from_log(th.as_tensor(log_ratio)).numpy()
    np.testing.assert_allclose(got, np.exp(np.clip(log_ratio, -20.0, 20.0)), rtol=1e-12)
    log_pi, log_mu = th.tensor([-1e4, -0.3, -2.0]), th.tensor([0.0, -1.1, -1e4])
    assert th.equal(ratio_from_log(log_importance_ratio(log_pi, log_mu)), importance_ratio(log_pi, log_mu))


def test_importance_ratio_carries_no_gradient() -> None:
    """Reference: rho is a constant weight (detached)."""
    log_pi = th.tensor([-1.0, -2.0], requires_grad=True)
    assert not importance_ratio(log_pi * 1.0, th.tensor([-1.5, -0.5])).requires_grad

"""
Trust-region projection (eq. 12) against an independent constrained solver, KKT conditions and edge cases; the entropy
bonus and the projected direction inside one ACER update.
"""

import copy

import numpy as np
import pytest
import torch as th
from scipy.optimize import minimize

import sb3_acer.acer as acer_module
from sb3_acer import ACER
from sb3_acer.acer import DIAGNOSTICS
from sb3_acer.trust_region import probability_trust_region, trust_region_projection


def _random_rows(n_rows: int, dim: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    g = rng.normal(size=(n_rows, dim)) * rng.uniform(0.1, 5.0, size=(n_rows, 1))
    k = rng.normal(size=(n_rows, dim)) * rng.uniform(0.1, 5.0, size=(n_rows, 1))
    return g, k


def _slsqp(g_row: np.ndarray, k_row: np.ndarray, delta: float) -> np.ndarray:
    """Independent reference: min ||z - g||^2 s.t. k.z <= delta, by SLSQP."""
    result = minimize(
        lambda z: np.sum((z - g_row) ** 2),
        x0=np.zeros_like(g_row),
        jac=lambda z: 2.0 * (z - g_row),
        constraints=[{"type": "ineq", "fun": lambda z: delta - k_row @ z, "jac": lambda z: -k_row}],
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 500},
    )
    # SLSQP may stop with "positive directional derivative" once at the optimum: accuracy is judged by the caller
    assert result.status in (0, 8), result.message
    return result.x


@pytest.mark.parametrize("dim", [1, 2, 5])
@pytest.mark.parametrize("delta", [0.1, 1.0, 3.0])
def test_projection_matches_constrained_solver(dim: int, delta: float) -> None:
    """Reference: scipy SLSQP on each row; the batch must contain both active and inactive constraints."""
    g, k = _random_rows(40, dim, seed=dim * 100 + int(10 * delta))
    z = trust_region_projection(th.as_tensor(g), th.as_tensor(k), delta).numpy()
    active = np.sum(k * g, axis=1) > delta
    assert active.any() and (~active).any()
    expected = np.stack([_slsqp(g[i], k[i], delta) for i in range(len(g))])
    np.testing.assert_allclose(z, expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize("dtype", [th.float32, th.float64])
def test_projection_satisfies_kkt_conditions(dtype: th.dtype) -> None:
    """
    Reference: the KKT conditions of the convex problem, checked directly: k.z <= delta (feasibility), g - z = lam k with
    lam >= 0 (stationarity, dual feasibility), lam (k.z - delta) = 0 (complementary slackness).
    """
    g, k = _random_rows(500, 4, seed=1)
    delta = 0.5
    tol = 1e-4 if dtype == th.float32 else 1e-10
    z = trust_region_projection(th.as_tensor(g, dtype=dtype), th.as_tensor(k, dtype=dtype), delta).double().numpy()
    k_dot_z = np.sum(k * z, axis=1)
    assert np.all(k_dot_z <= delta + tol * (1 + np.abs(k_dot_z)))
    lam = np.sum((g - z) * k, axis=1) / np.sum(k * k, axis=1)
    np.testing.assert_allclose(g - z, lam[:, None] * k, rtol=0, atol=tol * 10)
    assert np.all(lam >= -tol)
    np.testing.assert_allclose(lam * (k_dot_z - delta), 0.0, rtol=0, atol=tol * 100)
    # the active rows land exactly on the boundary
    active = np.sum(k * g, axis=1) > delta
    assert active.sum() > 50
    np.testing.assert_allclose(k_dot_z[active], delta, rtol=0, atol=tol * 10)


def test_projection_leaves_feasible_rows_unchanged() -> None:
    """Reference: where k.g <= delta the constraint is inactive, so z == g exactly."""
    g, k = _random_rows(200, 3, seed=2)
    delta = 1.0
    z = trust_region_projection(th.as_tensor(g), th.as_tensor(k), delta).numpy()
    inactive = np.sum(k * g, axis=1) <= delta
    assert inactive.sum() > 20
    np.testing.assert_array_equal(z[inactive], g[inactive])
    assert not np.allclose(z[~inactive], g[~inactive])


@pytest.mark.parametrize("dtype", [th.float32, th.float64])
def test_projection_with_zero_kl_gradient_is_identity_and_finite(dtype: th.dtype) -> None:
    """Reference: ||k|| = 0 (policy equals the average policy) means no constraint: z == g, never NaN."""
    g = th.tensor([[1e3, -2e3, 5.0], [0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], dtype=dtype)
    k = th.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]], dtype=dtype)
    z = trust_region_projection(g, k, 0.01)
    assert th.isfinite(z).all()
    zero = (k == 0).all(dim=1)
    assert th.equal(z[zero], g[zero])
    # the row with k != 0 and k.g = 6 > delta is projected onto k.z = delta
    assert th.allclose((z[2] * k[2]).sum(), th.tensor(0.01, dtype=dtype), rtol=0, atol=1e-6)
    # all-zero k: the whole batch is returned unchanged
    assert th.equal(trust_region_projection(g, th.zeros_like(g), 1.0), g)


@pytest.mark.parametrize("delta", [0.0, -1.0])
def test_projection_rejects_non_positive_delta(delta: float) -> None:
    """Reference: the radius must be > 0."""
    with pytest.raises(ValueError):
        trust_region_projection(th.ones(2, 3), th.ones(2, 3), delta)


@pytest.mark.parametrize("k_shape", [(2, 4), (3, 3), (3,)])
def test_projection_rejects_shape_mismatch(k_shape: tuple[int, ...]) -> None:
    """Reference: g and k must have one shape."""
    with pytest.raises(ValueError):
        trust_region_projection(th.ones(2, 3), th.ones(k_shape), 1.0)


# ---------------------------------------------------------------------------------------------------- in the algorithm


def _probability_reference(
    log_prob_grad: th.Tensor, logits: th.Tensor, average_logits: th.Tensor, delta: float
) -> tuple[th.Tensor, th.Tensor]:
    """
    Independent reference, float64: phi = pi as a leaf; g = grad_pi sum_a G(a) log pi(a), k = grad_pi KL[pi_avg || pi]
    by autograd; z by SLSQP row by row; the logits step is the vector-Jacobian product of z with softmax, by autograd.
    """
    pi = th.softmax(logits.double(), dim=-1).detach().requires_grad_(True)
    g = th.autograd.grad((log_prob_grad.double() * th.log(pi)).sum(), pi)[0]
    pi_avg = th.softmax(average_logits.double(), dim=-1)
    k = th.autograd.grad((pi_avg * (th.log(pi_avg) - th.log(pi))).sum(), pi)[0]
    z = th.stack([th.as_tensor(_slsqp(g[i].numpy(), k[i].numpy(), delta)) for i in range(g.shape[0])])
    leaf = logits.double().detach().requires_grad_(True)
    logits_step = th.autograd.grad((th.softmax(leaf, dim=-1) * z).sum(), leaf)[0]
    return logits_step, (k * g).sum(dim=-1) > delta


@pytest.mark.parametrize("delta", [0.05, 1.0])
def test_probability_trust_region_matches_autograd_and_solver(delta: float) -> None:
    gen = th.Generator().manual_seed(7)
    logits = th.randn(40, 4, generator=gen, dtype=th.float64) * 1.5
    average_logits = logits + 0.3 * th.randn(40, 4, generator=gen, dtype=th.float64)
    log_prob_grad = th.randn(40, 4, generator=gen, dtype=th.float64) * th.softmax(logits, dim=-1) * 3.0
    log_prob_grad[:, 0] += th.randn(40, generator=gen, dtype=th.float64)  # a taken action's truncated term
    step, active = probability_trust_region(
        log_prob_grad, th.log_softmax(logits, dim=-1), th.log_softmax(average_logits, dim=-1), delta
    )
    expected_step, expected_active = _probability_reference(log_prob_grad, logits, average_logits, delta)
    assert th.equal(active, expected_active) and 0 < int(active.sum()) < 40  # binds on some rows, not all
    th.testing.assert_close(step, expected_step, rtol=1e-5, atol=1e-6)
    # where it does not bind, the step is the logits gradient G - pi sum(G)
    pi = th.softmax(logits, dim=-1)
    free = ~active
    th.testing.assert_close(step[free], (log_prob_grad - pi * log_prob_grad.sum(-1, keepdim=True))[free])


def test_probability_trust_region_is_finite_for_near_deterministic_policies() -> None:
    """log pi down to -1e4 (pi underflows to 0) and a far average: the step stays finite, the region binds."""
    logits = th.tensor([[0.0, -1e4, -50.0], [0.0, 0.0, 0.0], [30.0, -30.0, 0.0]], dtype=th.float32)
    average_logits = th.tensor([[-1e4, 0.0, -50.0], [0.0, 1.0, 2.0], [-30.0, 30.0, 0.0]], dtype=th.float32)
    log_probs = th.log_softmax(logits, dim=-1)
    # rows 0 and 2 push down actions the average prefers and pi nearly never takes: k . g is of order exp(120) and more
    log_prob_grad = th.tensor([[1.0, -1e-30, 0.0], [0.5, -0.2, 0.1], [2.0, -1e-26, -3.0]], dtype=th.float32)
    step, active = probability_trust_region(log_prob_grad, log_probs, th.log_softmax(average_logits, dim=-1), 1.0)
    assert step.dtype == th.float32 and th.isfinite(step).all()
    assert active[0] and active[2]


def test_probability_trust_region_rejects_shape_mismatch() -> None:
    with pytest.raises(ValueError, match="one shape"):
        probability_trust_region(th.zeros(3, 2), th.zeros(3, 2), th.zeros(3, 4), 1.0)


@pytest.fixture(scope="module")
def trained_acer():
    """A small discrete ACER after 10 on-policy updates (so that the average policy differs from pi), and a batch."""
    th.manual_seed(0)
    np.random.seed(0)
    model = ACER(
        "MlpPolicy",
        "CartPole-v1",
        # SGD: the step is linear in the gradient (Adam's first step is lr * sign(grad), blind to its size)
        policy_kwargs=dict(net_arch=[16], optimizer_class=th.optim.SGD),
        n_steps=5,
        buffer_size=100,
        replay_ratio=0.0,
        learning_rate=0.05,
        trust_region=True,
        max_grad_norm=1e6,
        seed=0,
        device="cpu",
    )
    model.learn(50)
    batch = model.replay_buffer.latest(model.n_steps)
    state = copy.deepcopy(model.policy.state_dict()), copy.deepcopy(model.policy.optimizer.state_dict())
    return model, batch, state


def _one_update(model: ACER, batch, state, ent_coef: float, monkeypatch: pytest.MonkeyPatch) -> dict[str, th.Tensor]:
    """One `_update` from the saved state; returns the action_net parameters after it and the captured g, k, z."""
    model.policy.load_state_dict(state[0])
    model.policy.optimizer.load_state_dict(state[1])
    model.ent_coef = ent_coef
    captured: dict[str, th.Tensor] = {}

    def capture(g: th.Tensor, k: th.Tensor, delta: float) -> th.Tensor:
        z = trust_region_projection(g, k, delta)
        captured.update(g=g.detach().clone(), k=k.detach().clone(), z=z.detach().clone())
        return z

    monkeypatch.setattr(acer_module, "trust_region_projection", capture)
    th.manual_seed(0)
    np.random.seed(0)
    values = model._update(batch)
    captured["active"] = th.tensor(float(values[DIAGNOSTICS.index("trust_region_active")]))
    captured["weight"] = model.policy.action_net.weight.detach().clone()
    captured["bias"] = model.policy.action_net.bias.detach().clone()
    return captured


def test_entropy_bonus_reaches_the_projected_update(trained_acer, monkeypatch: pytest.MonkeyPatch) -> None:
    """
    Reference: the analytic entropy gradient of softmax logits, dH/dphi = -p (log p + H). In trust-region mode the g
    handed to the projection must move by ent_coef * dH/dphi, and the resulting action_net update must change with
    ent_coef (while the same ent_coef twice gives the same update, so the difference is not noise).
    """
    model, batch, state = trained_acer
    n_rows = batch.rewards.numel()
    model.policy.load_state_dict(state[0])
    with th.no_grad():
        phi = model.policy.statistics(batch.observations)[0][:n_rows].double()
    log_p = th.log_softmax(phi, dim=-1)
    p = log_p.exp()
    entropy_grad = -p * (log_p + (-(p * log_p).sum(dim=-1, keepdim=True)))

    # a radius that binds on some rows, so that the projection is active in this check
    model.trust_region_delta = 1e6
    probe = _one_update(model, batch, state, 0.0, monkeypatch)
    k_dot_g = (probe["k"] * probe["g"]).sum(dim=-1)
    assert k_dot_g.max() > 0 and probe["k"].norm(dim=-1).min() > 0
    model.trust_region_delta = 0.5 * float(k_dot_g.max())

    base = _one_update(model, batch, state, 0.0, monkeypatch)
    again = _one_update(model, batch, state, 0.0, monkeypatch)
    bonus = _one_update(model, batch, state, 0.5, monkeypatch)
    assert not th.equal(base["z"], base["g"])  # the trust region binds
    # train/trust_region_active: the share of states with k . g > delta (eq. 12's max(0, .) positive), here 0 < . < 1
    binding = ((base["k"] * base["g"]).sum(dim=-1) > model.trust_region_delta).double().mean()
    assert 0.0 < float(binding) < 1.0 and float(base["active"]) == pytest.approx(float(binding), abs=1e-6)
    assert th.equal(base["weight"], again["weight"]) and th.equal(base["bias"], again["bias"])
    np.testing.assert_allclose((bonus["g"] - base["g"]).double().numpy(), 0.5 * entropy_grad.numpy(), rtol=1e-4, atol=1e-6)
    assert (bonus["weight"] - base["weight"]).abs().max() > 1e-5
    assert (bonus["bias"] - base["bias"]).abs().max() > 1e-5


def test_projected_direction_is_backpropagated_as_a_mean(trained_acer, monkeypatch: pytest.MonkeyPatch) -> None:
    """
    Reference: chain rule. The logits are W h + b, so one SGD step on -mean_t(z_t . phi_t) moves the action_net bias by
    lr * mean_t(z_t) (the critic has its own layers, and max_grad_norm is too large to clip).
    """
    model, batch, state = trained_acer
    model.policy.load_state_dict(state[0])
    bias_before = model.policy.action_net.bias.detach().clone()
    model.trust_region_delta = 1e-3
    out = _one_update(model, batch, state, 0.01, monkeypatch)
    lr = model.policy.optimizer.param_groups[0]["lr"]
    assert not th.equal(out["z"], out["g"])
    th.testing.assert_close(out["bias"] - bias_before, lr * out["z"].mean(dim=0), rtol=1e-4, atol=1e-7)

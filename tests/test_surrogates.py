"""
Truncated importance sampling with bias correction (eq. 9 and 16): unbiasedness against the on-policy gradient,
detached weights, and finite values for degenerate policies.
"""

import math

import numpy as np
import pytest
import torch as th
from torch.nn import functional as F

from sb3_acer.distributions import gaussian_log_prob
from sb3_acer.surrogates import continuous_policy_surrogate, discrete_policy_surrogate

# ---------------------------------------------------------------------------------------------------- discrete (eq. 9)

PHI = th.tensor([0.8, -0.4, 1.5, 0.1], dtype=th.float64)
BEHAVIOUR_LOGITS = th.tensor([-0.5, 1.0, 0.2, 0.7], dtype=th.float64)
Q = th.tensor([1.0, -2.0, 0.5, 3.0], dtype=th.float64)


def _expected_discrete_gradient(phi: th.Tensor, behaviour_logits: th.Tensor, q: th.Tensor, clip: float) -> th.Tensor:
    """E_{a ~ mu}[grad_phi (truncated + correction)] by exact enumeration, with q_ret = Q(a)."""
    n_actions = phi.shape[0]
    phi = phi.clone().requires_grad_(True)
    log_probs = F.log_softmax(phi, dim=-1).expand(n_actions, n_actions)  # one row per taken action a
    behaviour_log_probs = F.log_softmax(behaviour_logits, dim=-1)
    surrogate = discrete_policy_surrogate(
        log_probs,
        behaviour_log_probs.expand(n_actions, n_actions),
        th.arange(n_actions),
        q_ret=q,
        q_values=q.expand(n_actions, n_actions),
        truncation_clip=clip,
    )
    objective = (behaviour_log_probs.exp() * (surrogate.truncated + surrogate.correction)).sum()
    return th.autograd.grad(objective, phi)[0]


def _on_policy_gradient(phi: th.Tensor, q: th.Tensor) -> th.Tensor:
    """Independent reference: autograd of the expected value sum_a softmax(phi)_a Q(a)."""
    phi = phi.clone().requires_grad_(True)
    return th.autograd.grad((F.softmax(phi, dim=-1) * q).sum(), phi)[0]


@pytest.mark.parametrize("clip", [0.0, 0.5, 1.0, 2.0, 1e6])
def test_discrete_estimator_is_unbiased(clip: float) -> None:
    """Reference: exact E_{a~mu} of the eq. 9 gradient equals grad_phi sum_a pi(a) Q(a) (autograd of the expectation)."""
    ratios = F.softmax(PHI, dim=-1) / F.softmax(BEHAVIOUR_LOGITS, dim=-1)
    assert (ratios > 1.0).any() and (ratios < 1.0).any() and (ratios > 2.0).any()  # truncation bites for c = 1, 2
    expected = _on_policy_gradient(PHI, Q)
    got = _expected_discrete_gradient(PHI, BEHAVIOUR_LOGITS, Q, clip)
    assert expected.abs().max() > 0.1
    th.testing.assert_close(got, expected, rtol=1e-10, atol=1e-12)


def test_discrete_estimator_is_unbiased_on_random_problems() -> None:
    """Reference: as above, on random logits, behaviours, Q vectors and 2..6 actions."""
    gen = th.Generator().manual_seed(0)
    for _ in range(20):
        n_actions = int(th.randint(2, 7, (1,), generator=gen))
        phi, behaviour, q = (th.randn(n_actions, generator=gen, dtype=th.float64) * 2.0 for _ in range(3))
        clip = float(th.rand(1, generator=gen, dtype=th.float64)) * 3.0
        got = _expected_discrete_gradient(phi, behaviour, q, clip)
        th.testing.assert_close(got, _on_policy_gradient(phi, q), rtol=1e-9, atol=1e-12)


def test_discrete_truncation_without_correction_is_biased() -> None:
    """Control for the unbiasedness test: the truncated term alone (c = 1) misses the on-policy gradient."""
    n_actions = PHI.shape[0]
    phi = PHI.clone().requires_grad_(True)
    behaviour_log_probs = F.log_softmax(BEHAVIOUR_LOGITS, dim=-1)
    surrogate = discrete_policy_surrogate(
        F.log_softmax(phi, dim=-1).expand(n_actions, n_actions),
        behaviour_log_probs.expand(n_actions, n_actions),
        th.arange(n_actions),
        Q,
        Q.expand(n_actions, n_actions),
        1.0,
    )
    got = th.autograd.grad((behaviour_log_probs.exp() * surrogate.truncated).sum(), phi)[0]
    assert (got - _on_policy_gradient(PHI, Q)).abs().max() > 1e-2


def test_discrete_weights_and_advantages_are_detached() -> None:
    """
    Reference: hand formula with numpy constants, grad_phi log softmax(phi)_b = e_b - pi, so the correction gradient is
    w * A - pi * sum(w * A) with w_b = [1 - c / rho_b]_+ pi_b, A_b = Q_b - V; the truncated one is
    min(c, rho_a) (Q^ret - V) (e_a - pi). No gradient reaches mu, Q or q_ret.
    """
    clip = 1.0
    pi = F.softmax(PHI, dim=-1).numpy()
    mu = F.softmax(BEHAVIOUR_LOGITS, dim=-1).numpy()
    q = Q.numpy()
    value = float(pi @ q)
    weights = np.maximum(0.0, 1.0 - clip / (pi / mu)) * pi
    expected_correction = weights * (q - value) - pi * np.sum(weights * (q - value))
    action, q_ret = 1, 4.0
    one_hot = np.eye(len(pi))[action]
    expected_truncated = min(clip, pi[action] / mu[action]) * (q_ret - value) * (one_hot - pi)

    phi = PHI.clone().requires_grad_(True)
    behaviour_log_probs = F.log_softmax(BEHAVIOUR_LOGITS, dim=-1).unsqueeze(0).requires_grad_(True)
    q_values = Q.unsqueeze(0).clone().requires_grad_(True)
    q_ret_t = th.tensor([q_ret], dtype=th.float64, requires_grad=True)
    surrogate = discrete_policy_surrogate(
        F.log_softmax(phi, dim=-1).unsqueeze(0), behaviour_log_probs, th.tensor([action]), q_ret_t, q_values, clip
    )
    inputs = (phi, behaviour_log_probs, q_values, q_ret_t)
    grad_correction = th.autograd.grad(surrogate.correction.sum(), inputs, allow_unused=True, retain_graph=True)
    grad_truncated = th.autograd.grad(surrogate.truncated.sum(), inputs, allow_unused=True)
    np.testing.assert_allclose(grad_correction[0].numpy(), expected_correction, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(grad_truncated[0].numpy(), expected_truncated, rtol=1e-10, atol=1e-12)
    for grad in (*grad_correction[1:], *grad_truncated[1:]):
        assert grad is None or not grad.any()
    assert not surrogate.truncated_weight.requires_grad
    np.testing.assert_allclose(surrogate.truncated_weight.numpy(), [min(clip, pi[action] / mu[action])], rtol=1e-12)


@pytest.mark.parametrize("dtype", [th.float32, th.float64])
def test_discrete_near_deterministic_policy_is_finite(dtype: th.dtype) -> None:
    """Reference: finiteness, with logits [50, -50, 0] against uniform and against near-deterministic behaviours."""
    logits = th.tensor([[50.0, -50.0, 0.0]] * 3 + [[-50.0, 50.0, 0.0]] * 3, dtype=dtype)
    behaviour_logits = th.tensor([[0.0, 0.0, 0.0]] * 3 + [[50.0, -50.0, 0.0]] * 3, dtype=dtype)
    for clip in (0.0, 1.0, 10.0):
        phi = logits.clone().requires_grad_(True)
        surrogate = discrete_policy_surrogate(
            F.log_softmax(phi, dim=-1),
            F.log_softmax(behaviour_logits, dim=-1),
            th.tensor([0, 1, 2, 0, 1, 2]),
            q_ret=th.tensor([1.0, -1.0, 2.0, 1.0, -1.0, 2.0], dtype=dtype),
            q_values=th.tensor([[1.0, -3.0, 0.5]] * 6, dtype=dtype),
            truncation_clip=clip,
        )
        grad = th.autograd.grad((surrogate.truncated + surrogate.correction).sum(), phi)[0]
        for tensor in (surrogate.truncated, surrogate.correction, surrogate.truncated_weight, grad):
            assert th.isfinite(tensor).all()


# ---------------------------------------------------------------------------------------------------- continuous (eq. 16)

N_SAMPLES = 200_000


def _quadratic(actions: th.Tensor, a_mat: th.Tensor, b_vec: th.Tensor) -> th.Tensor:
    """Q(a) = a^T A a + b^T a, shape (N,)."""
    return ((actions @ a_mat) * actions).sum(dim=-1) + actions @ b_vec


def _analytic_gradient(mean: th.Tensor, log_std: th.Tensor, a_mat: th.Tensor, b_vec: th.Tensor) -> th.Tensor:
    """
    Independent reference: E_pi[Q] = m^T A m + b^T m + sum_i A_ii sigma_i^2 for pi = N(m, diag(sigma^2)), so
    grad_m = 2 A m + b and grad_{log sigma_i} = 2 A_ii sigma_i^2.
    """
    return th.cat([2.0 * a_mat @ mean + b_vec, 2.0 * th.diagonal(a_mat) * th.exp(2.0 * log_std)])


def _monte_carlo_gradient(
    mean, log_std, mu_mean, mu_log_std, a_mat, b_vec, value, clip, seed, with_correction=True, n_draws=None
):
    """
    Per-sample gradients w.r.t. phi = (mean, log_std) of (truncated + correction), a ~ mu, a' ~ pi (no gradient);
    with ``n_draws`` = k, k draws of a' per sample, ``(k, N, d)``.
    """
    dim = mean.shape[0]
    gen = th.Generator().manual_seed(seed)
    actions = mu_mean + mu_log_std.exp() * th.randn(N_SAMPLES, dim, generator=gen, dtype=th.float64)
    shape = (N_SAMPLES, dim) if n_draws is None else (n_draws, N_SAMPLES, dim)
    sampled = mean + log_std.exp() * th.randn(shape, generator=gen, dtype=th.float64)
    phi = th.cat([mean, log_std]).expand(N_SAMPLES, 2 * dim).clone().requires_grad_(True)
    pi_mean, pi_log_std = phi[:, :dim], phi[:, dim:]
    surrogate = continuous_policy_surrogate(
        log_prob_taken=gaussian_log_prob(actions, pi_mean, pi_log_std),
        behaviour_log_prob_taken=gaussian_log_prob(actions, mu_mean.expand_as(actions), mu_log_std.expand_as(actions)),
        q_opc=_quadratic(actions, a_mat, b_vec),
        log_prob_sampled=gaussian_log_prob(sampled, pi_mean, pi_log_std),
        behaviour_log_prob_sampled=gaussian_log_prob(sampled, mu_mean.expand_as(sampled), mu_log_std.expand_as(sampled)),
        q_sampled=_quadratic(sampled, a_mat, b_vec),
        values=th.full((N_SAMPLES,), value, dtype=th.float64),
        truncation_clip=clip,
    )
    objective = surrogate.truncated + surrogate.correction if with_correction else surrogate.truncated
    return th.autograd.grad(objective.sum(), phi)[0]  # (N, 2d): row i = sample i


CONTINUOUS_CASES = {
    "1d": dict(
        mean=[0.4],
        log_std=[math.log(0.7)],
        mu_mean=[0.0],
        mu_log_std=[0.0],
        a_mat=[[-1.5]],
        b_vec=[0.8],
        value=2.0,
    ),
    "2d": dict(
        mean=[0.3, -0.2],
        log_std=[math.log(0.6), math.log(0.9)],
        mu_mean=[0.0, 0.1],
        mu_log_std=[0.0, math.log(1.2)],
        a_mat=[[-1.0, 0.3], [0.3, -0.5]],
        b_vec=[0.5, -0.2],
        value=-1.0,
    ),
}


@pytest.mark.parametrize("case", sorted(CONTINUOUS_CASES))
@pytest.mark.parametrize("clip", [0.0, 0.5, 1.0, 10.0])
def test_continuous_estimator_is_unbiased(case: str, clip: float) -> None:
    """
    Reference: the analytic on-policy gradient of E_pi[Q] for a quadratic Q; the Monte Carlo mean of eq. 16 over 200k
    samples (a ~ mu, a' ~ pi, q_opc = Q(a), q_sampled = Q(a'), constant baseline V) must match within 5 standard errors.
    """
    params = {key: th.tensor(value, dtype=th.float64) for key, value in CONTINUOUS_CASES[case].items() if key != "value"}
    value = CONTINUOUS_CASES[case]["value"]
    expected = _analytic_gradient(params["mean"], params["log_std"], params["a_mat"], params["b_vec"])
    grads = _monte_carlo_gradient(**params, value=value, clip=clip, seed=int(10 * clip) + len(case))
    mean, stderr = grads.mean(dim=0), grads.std(dim=0) / math.sqrt(N_SAMPLES)
    assert (stderr < 0.02).all()  # the test has the power to see biases of ~0.1
    assert ((mean - expected).abs() < 5.0 * stderr + 1e-9).all(), (mean, expected, stderr)


@pytest.mark.parametrize("clip", [0.0, 1.0])
def test_continuous_estimator_with_several_draws_is_unbiased_with_less_variance(clip: float) -> None:
    """
    Reference: the analytic on-policy gradient, as above, for eq. 16 with k = 4 draws of a' per state averaged. With
    c = 0 the truncated term is 0 and the correction is (Q(a') - V) grad log pi(a'): the mean of 4 independent draws
    has a quarter of one draw's variance, coordinate by coordinate (checked within 20% on 200k samples).
    """
    case = "2d"
    params = {key: th.tensor(value, dtype=th.float64) for key, value in CONTINUOUS_CASES[case].items() if key != "value"}
    value = CONTINUOUS_CASES[case]["value"]
    expected = _analytic_gradient(params["mean"], params["log_std"], params["a_mat"], params["b_vec"])
    grads = _monte_carlo_gradient(**params, value=value, clip=clip, seed=7, n_draws=4)
    mean, stderr = grads.mean(dim=0), grads.std(dim=0) / math.sqrt(N_SAMPLES)
    assert ((mean - expected).abs() < 5.0 * stderr + 1e-9).all(), (mean, expected, stderr)
    if clip == 0.0:
        one_draw = _monte_carlo_gradient(**params, value=value, clip=clip, seed=8)
        ratio = one_draw.var(dim=0) / grads.var(dim=0)
        assert ((ratio > 0.8 * 4) & (ratio < 1.2 * 4)).all(), ratio


def test_continuous_truncation_without_correction_is_biased() -> None:
    """Control for the unbiasedness test: on the same draws, the truncated term alone (c = 0.5) misses the gradient."""
    params = {key: th.tensor(value, dtype=th.float64) for key, value in CONTINUOUS_CASES["1d"].items() if key != "value"}
    expected = _analytic_gradient(params["mean"], params["log_std"], params["a_mat"], params["b_vec"])
    truncated_only = _monte_carlo_gradient(**params, value=2.0, clip=0.5, seed=1, with_correction=False).mean(dim=0)
    assert (truncated_only - expected).abs().max() > 0.2


def test_continuous_weights_are_detached() -> None:
    """Reference: hand formula d/d(log pi) of each term is its constant weight times its detached advantage."""
    log_prob_taken = th.tensor([-1.0, -0.5, -2.0], dtype=th.float64, requires_grad=True)
    log_prob_sampled = th.tensor([-0.7, -3.0, -0.2], dtype=th.float64, requires_grad=True)
    behaviour_taken = th.tensor([-2.0, -0.1, -2.0], dtype=th.float64, requires_grad=True)
    behaviour_sampled = th.tensor([-0.1, -1.0, -4.0], dtype=th.float64, requires_grad=True)
    q_opc = th.tensor([1.0, 2.0, -1.0], dtype=th.float64, requires_grad=True)
    q_sampled = th.tensor([0.5, -2.0, 3.0], dtype=th.float64, requires_grad=True)
    values = th.tensor([0.2, 0.3, -0.4], dtype=th.float64, requires_grad=True)
    clip = 1.5
    surrogate = continuous_policy_surrogate(
        log_prob_taken, behaviour_taken, q_opc, log_prob_sampled, behaviour_sampled, q_sampled, values, clip
    )
    inputs = (log_prob_taken, log_prob_sampled, behaviour_taken, behaviour_sampled, q_opc, q_sampled, values)
    grads = th.autograd.grad((surrogate.truncated + surrogate.correction).sum(), inputs, allow_unused=True)
    rho = np.exp([1.0, -0.4, 0.0])
    rho_sampled = np.exp([-0.6, -2.0, 3.8])
    adv_taken = np.array([0.8, 1.7, -0.6])
    adv_sampled = np.array([0.3, -2.3, 3.4])
    np.testing.assert_allclose(grads[0].numpy(), np.minimum(clip, rho) * adv_taken, rtol=1e-12)
    np.testing.assert_allclose(grads[1].numpy(), np.maximum(0.0, 1.0 - clip / rho_sampled) * adv_sampled, rtol=1e-12)
    for grad in grads[2:]:
        assert grad is None or not grad.any()
    assert not surrogate.truncated_weight.requires_grad


@pytest.mark.parametrize("dtype", [th.float32, th.float64])
def test_continuous_degenerate_gaussians_are_finite(dtype: th.dtype) -> None:
    """Reference: finiteness of outputs and gradients for log_std = -20 and means of +-1e4, both ways round."""
    gen = th.Generator().manual_seed(0)
    n, dim = 64, 2
    cases = [
        (th.full((dim,), 1e4), th.full((dim,), -20.0), th.full((dim,), -1e4), th.full((dim,), 2.0)),
        (th.full((dim,), -1e4), th.full((dim,), 2.0), th.full((dim,), 1e4), th.full((dim,), -20.0)),
        (th.zeros(dim), th.full((dim,), -20.0), th.zeros(dim), th.full((dim,), -20.0)),
    ]
    for mean, log_std, mu_mean, mu_log_std in cases:
        mean, log_std, mu_mean, mu_log_std = (x.to(dtype) for x in (mean, log_std, mu_mean, mu_log_std))
        actions = mu_mean + mu_log_std.exp() * th.randn(n, dim, generator=gen, dtype=dtype)
        sampled = mean + log_std.exp() * th.randn(n, dim, generator=gen, dtype=dtype)
        phi = th.cat([mean, log_std]).expand(n, 2 * dim).clone().requires_grad_(True)
        for clip in (0.0, 1.0, 10.0):
            surrogate = continuous_policy_surrogate(
                gaussian_log_prob(actions, phi[:, :dim], phi[:, dim:]),
                gaussian_log_prob(actions, mu_mean.expand_as(actions), mu_log_std.expand_as(actions)),
                (actions**2).sum(dim=-1).clamp(max=10.0),
                gaussian_log_prob(sampled, phi[:, :dim], phi[:, dim:]),
                gaussian_log_prob(sampled, mu_mean.expand_as(sampled), mu_log_std.expand_as(sampled)),
                (sampled**2).sum(dim=-1).clamp(max=10.0),
                th.ones(n, dtype=dtype),
                clip,
            )
            grad = th.autograd.grad((surrogate.truncated + surrogate.correction).sum(), phi)[0]
            for tensor in (surrogate.truncated, surrogate.correction, surrogate.truncated_weight, grad):
                assert th.isfinite(tensor).all()


def test_continuous_sampled_arguments_of_the_wrong_rank_raise() -> None:
    """Reference: the sampled log-densities are (N,) or (k, N); (k, m, N) names the argument and the shape it got."""
    n = 4
    taken = th.zeros(n, dtype=th.float64)
    wrong = th.zeros(2, 3, n, dtype=th.float64)
    with pytest.raises(ValueError, match=r"log_prob_sampled .*\(2, 3, 4\)"):
        continuous_policy_surrogate(taken, taken, taken, wrong, wrong, wrong, taken, 1.0)

"""
Closed-form gradients w.r.t. the distribution statistics phi, used by the update instead of autograd, against
autograd of the reference functions: the eq. 9 surrogate, the policy entropy, and the KL to the average policy (k).
"""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from torch.nn import functional as F

from sb3_acer.distributions import LOG_STD_MAX, LOG_STD_MIN, CategoricalLogits, DiagGaussian
from sb3_acer.policies import ACERPolicy
from sb3_acer.surrogates import (
    continuous_policy_gradient,
    continuous_policy_surrogate,
    discrete_log_prob_gradient,
    discrete_policy_surrogate,
)


def _autograd(fn, stats: th.Tensor) -> th.Tensor:
    """Reference: the gradient of ``fn(stats).sum()`` w.r.t. ``stats`` (each row's output depends on its row only)."""
    leaf = stats.detach().clone().requires_grad_(True)
    total = fn(leaf).sum()
    if not total.requires_grad:  # does not depend on phi (the entropy of a fixed-std Gaussian)
        return th.zeros_like(stats)
    return th.autograd.grad(total, leaf)[0]


def _discrete_problem(n_rows: int, n_actions: int, seed: int) -> dict[str, th.Tensor]:
    """Random float64 logits (some near-deterministic rows), behaviour log-probabilities, actions, Q and Q^ret."""
    gen = th.Generator().manual_seed(seed)
    logits = th.randn(n_rows, n_actions, generator=gen, dtype=th.float64) * 2.0
    logits[: n_rows // 4] *= 15.0  # near-deterministic pi: ratios far from 1, exercising the clamps
    behaviour_logits = th.randn(n_rows, n_actions, generator=gen, dtype=th.float64) * 2.0
    return dict(
        logits=logits,
        behaviour_log_probs=F.log_softmax(behaviour_logits, dim=-1),
        actions=th.randint(n_actions, (n_rows,), generator=gen),
        q_ret=th.randn(n_rows, generator=gen, dtype=th.float64) * 3.0,
        q_values=th.randn(n_rows, n_actions, generator=gen, dtype=th.float64) * 3.0,
    )


@pytest.mark.parametrize("clip", [0.0, 0.5, 1.0, 10.0, 1e6])
@pytest.mark.parametrize("n_actions", [2, 5])
def test_discrete_log_prob_and_logits_gradients_match_autograd_of_the_surrogate(clip: float, n_actions: int) -> None:
    """Reference: discrete_policy_surrogate (its values) and autograd of its truncated + correction w.r.t. the logits."""
    for seed in range(3):
        p = _discrete_problem(64, n_actions, seed)
        args = (p["behaviour_log_probs"], p["actions"], p["q_ret"], p["q_values"], clip)

        def objective(logits: th.Tensor, args=args) -> th.Tensor:
            surrogate = discrete_policy_surrogate(F.log_softmax(logits, dim=-1), *args)
            return surrogate.truncated + surrogate.correction

        def log_prob_objective(log_probs: th.Tensor, args=args) -> th.Tensor:
            surrogate = discrete_policy_surrogate(log_probs, *args)
            return surrogate.truncated + surrogate.correction

        log_probs = F.log_softmax(p["logits"], dim=-1)
        reference = discrete_policy_surrogate(log_probs, *args)
        surrogate, log_prob_grad = discrete_log_prob_gradient(log_probs, *args)
        for name in ("truncated", "correction", "truncated_weight"):
            th.testing.assert_close(getattr(surrogate, name), getattr(reference, name), rtol=1e-12, atol=1e-12)
        # G: the log-probabilities as independent coordinates (pi(a) in the correction weight is a constant)
        th.testing.assert_close(log_prob_grad, _autograd(log_prob_objective, log_probs), rtol=1e-10, atol=1e-12)
        grad = CategoricalLogits(n_actions).logits_gradient(p["logits"], log_prob_grad)
        th.testing.assert_close(grad, _autograd(objective, p["logits"]), rtol=1e-10, atol=1e-12)
        assert not grad.requires_grad and not log_prob_grad.requires_grad


def test_categorical_entropy_log_prob_gradient_matches_autograd() -> None:
    """Reference: autograd of -sum exp(l) l w.r.t. l = log pi (independent coordinates), and of H w.r.t. the logits."""
    logits = th.randn(32, 5, generator=th.Generator().manual_seed(3), dtype=th.float64) * 2.0
    distribution = CategoricalLogits(5)
    log_probs = F.log_softmax(logits, dim=-1)
    expected = _autograd(lambda log_p: -(log_p.exp() * log_p).sum(dim=-1), log_probs)
    got = distribution.entropy_log_prob_gradient(logits)
    th.testing.assert_close(got, expected, rtol=1e-10, atol=1e-12)
    th.testing.assert_close(distribution.logits_gradient(logits, got), distribution.entropy_gradient(logits))


def _policy(discrete: bool, learn_std: bool = True, action_dim: int = 3) -> ACERPolicy:
    action_space = spaces.Discrete(4) if discrete else spaces.Box(-1.0, 1.0, (action_dim,), dtype=np.float32)
    observation_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
    return ACERPolicy(observation_space, action_space, lambda _: 1e-3, learn_std=learn_std, log_std_init=-0.5)


def _stats(policy: ACERPolicy, n_rows: int, seed: int) -> th.Tensor:
    """Random float64 phi; for a learned log-std, some entries below LOG_STD_MIN and above LOG_STD_MAX (clamped)."""
    gen = th.Generator().manual_seed(seed)
    width = policy.action_dim * (2 if not policy.is_discrete and policy.learn_std else 1)
    stats = th.randn(n_rows, width, generator=gen, dtype=th.float64) * 2.0
    if not policy.is_discrete and policy.learn_std:
        log_std = stats[:, policy.action_dim :]
        log_std[0] = LOG_STD_MIN - 3.0
        log_std[1] = LOG_STD_MAX + 1.0
        log_std[2, 0] = LOG_STD_MAX + 0.5
    return stats


CASES = [
    pytest.param(dict(discrete=True), id="discrete"),
    pytest.param(dict(discrete=False, learn_std=True), id="box-learned-std"),
    pytest.param(dict(discrete=False, learn_std=False), id="box-fixed-std"),
]


@pytest.mark.parametrize("case", CASES)
def test_entropy_gradient_matches_autograd(case: dict) -> None:
    """Reference: autograd of ACERPolicy.entropy (the clamp of the log-std included)."""
    policy = _policy(**case).double()
    for seed in range(3):
        stats = _stats(policy, 32, seed)
        th.testing.assert_close(
            policy.distribution.entropy_gradient(stats), _autograd(policy.distribution.entropy, stats), rtol=1e-10, atol=1e-12
        )


@pytest.mark.parametrize("case", CASES)
def test_kl_gradient_matches_autograd(case: dict) -> None:
    """Reference: autograd of ACERPolicy.kl_from_average w.r.t. phi (k of eq. 11), phi_avg held fixed."""
    policy = _policy(**case).double()
    for seed in range(3):
        stats, average_stats = _stats(policy, 32, seed), _stats(policy, 32, seed + 100)
        expected = _autograd(lambda phi, avg=average_stats: policy.distribution.kl(avg, phi), stats)
        th.testing.assert_close(policy.distribution.kl_gradient(average_stats, stats), expected, rtol=1e-10, atol=1e-12)
        # at phi = phi_avg the KL is minimal: k = 0 (where the log-std is not clamped)
        same = policy.distribution.kl_gradient(stats, stats)
        if policy.is_discrete or not policy.learn_std:
            th.testing.assert_close(same, th.zeros_like(same), rtol=0, atol=1e-12)


def test_discrete_sample_draws_what_categorical_draws() -> None:
    """Reference: th.distributions.Categorical(logits).sample(shape) with the same generator state."""
    policy = _policy(discrete=True)
    stats = th.randn(7, 4) * 3.0
    for shape in (None, 1, 5):
        th.manual_seed(3)
        expected = th.distributions.Categorical(logits=stats).sample(th.Size([] if shape is None else [shape]))
        th.manual_seed(3)
        th.testing.assert_close(policy.distribution.sample(stats, shape), expected, rtol=0, atol=0)


def test_update_clip_grad_norm_matches_torch() -> None:
    """Reference: th.nn.utils.clip_grad_norm_ (the returned norm and the scaled gradients), clipping and not."""
    from sb3_acer.utils import clip_grad_norm_

    gen = th.Generator().manual_seed(0)
    shapes = [(64, 4), (64,), (2, 64), (2,)]
    for max_norm in (0.1, 1e6):
        grads = [th.randn(shape, generator=gen) for shape in shapes]
        ours = [th.zeros(shape, requires_grad=True) for shape in shapes]
        theirs = [th.zeros(shape, requires_grad=True) for shape in shapes]
        for a, b, grad in zip(ours, theirs, grads):
            a.grad, b.grad = grad.clone(), grad.clone()
        th.testing.assert_close(clip_grad_norm_(ours, max_norm), th.nn.utils.clip_grad_norm_(theirs, max_norm))
        for a, b in zip(ours, theirs):
            th.testing.assert_close(a.grad, b.grad)


@pytest.mark.parametrize("learn_std", [True, False])
def test_gaussian_log_prob_gradient_matches_autograd(learn_std: bool) -> None:
    """Reference: autograd of DiagGaussian.log_prob w.r.t. phi (the clamp of the log-std included)."""
    policy = _policy(discrete=False, learn_std=learn_std).double()
    distribution = policy.distribution
    assert isinstance(distribution, DiagGaussian)
    for seed in range(3):
        stats = _stats(policy, 32, seed)
        actions = th.randn(32, 3, generator=th.Generator().manual_seed(seed + 7), dtype=th.float64) * 1.5
        expected = _autograd(lambda phi, a=actions: distribution.log_prob(phi, a), stats)
        th.testing.assert_close(distribution.log_prob_gradient(stats, actions), expected, rtol=1e-10, atol=1e-12)
    # several actions per state, stacked (k, N, d) as the update passes the taken and the sampled one: row j of the
    # result is autograd of log f(a_j | phi) for the j-th set of actions
    stacked = th.randn(2, 32, 3, generator=th.Generator().manual_seed(11), dtype=th.float64) * 1.5
    got = distribution.log_prob_gradient(stats, stacked)
    assert got.shape == (2, *stats.shape)
    for j in range(2):
        expected = _autograd(lambda phi, a=stacked[j]: distribution.log_prob(phi, a), stats)
        th.testing.assert_close(got[j], expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("clip", [0.5, 1.0, 10.0])
@pytest.mark.parametrize("learn_std", [True, False])
@pytest.mark.parametrize("n_draws", [1, 3])
def test_continuous_policy_gradient_matches_autograd_of_the_surrogate(clip: float, learn_std: bool, n_draws: int) -> None:
    """
    Reference: autograd of eq. 16's surrogate (continuous_policy_surrogate) w.r.t. phi, through log_prob; with
    ``n_draws`` sampled actions per state (``(k, N, d)``), also the mean of the ``k`` one-draw gradients.
    """
    policy = _policy(discrete=False, learn_std=learn_std).double()
    distribution = policy.distribution
    assert isinstance(distribution, DiagGaussian)
    gen = th.Generator().manual_seed(3)
    stats = _stats(policy, 64, 5)
    mean, log_std = distribution.mean_log_std(stats)
    behaviour = th.cat([mean + 0.5 * th.randn(mean.shape, generator=gen, dtype=th.float64), log_std + 0.3], dim=-1)
    actions = mean + th.randn(mean.shape, generator=gen, dtype=th.float64)
    draws = th.Size([n_draws]) if n_draws > 1 else th.Size([])  # (k, N, d), or (N, d) for one draw
    sampled = mean + th.randn(draws + mean.shape, generator=gen, dtype=th.float64)
    q_opc, values = (th.randn(64, generator=gen, dtype=th.float64) for _ in range(2))
    q_sampled = th.randn((*draws, 64), generator=gen, dtype=th.float64)

    def inputs(phi: th.Tensor) -> tuple[th.Tensor, ...]:
        return (
            distribution.log_prob(phi, actions),
            distribution.behaviour_log_prob(behaviour, actions),
            q_opc,
            distribution.log_prob(phi, sampled),
            distribution.behaviour_log_prob(behaviour, sampled),
            q_sampled,
            values,
        )

    def objective(phi: th.Tensor) -> th.Tensor:
        surrogate = continuous_policy_surrogate(*inputs(phi), clip)
        return surrogate.truncated + surrogate.correction

    surrogate, grad = continuous_policy_gradient(
        *inputs(stats),
        clip,
        distribution.log_prob_gradient(stats, actions),
        distribution.log_prob_gradient(stats, sampled),
    )
    reference = continuous_policy_surrogate(*inputs(stats), clip)
    th.testing.assert_close(grad, _autograd(objective, stats), rtol=1e-10, atol=1e-12)
    for got, want in zip(surrogate, reference):
        th.testing.assert_close(got, want.detach(), rtol=1e-12, atol=1e-12)
    if clip < 10.0:  # the bias correction is active in some rows, and so is its gradient
        assert (reference.correction != 0).any()
    if n_draws > 1:  # the k-draw gradient is the mean of the one-draw gradients, draw by draw
        log_prob_taken, behaviour_taken, _, log_prob_sampled, behaviour_sampled, _, _ = inputs(stats)
        one_draw = [
            continuous_policy_gradient(
                log_prob_taken,
                behaviour_taken,
                q_opc,
                log_prob_sampled[j],
                behaviour_sampled[j],
                q_sampled[j],
                values,
                clip,
                distribution.log_prob_gradient(stats, actions),
                distribution.log_prob_gradient(stats, sampled[j]),
            )[1]
            for j in range(n_draws)
        ]
        th.testing.assert_close(grad, th.stack(one_draw).mean(dim=0), rtol=1e-10, atol=1e-12)

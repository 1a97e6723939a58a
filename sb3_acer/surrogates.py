"""
Pure functions for ACER's truncated importance sampling with bias correction.

Each function returns per-row *surrogate objectives*: scalars whose gradient w.r.t. the policy's
log-probabilities (and through them w.r.t. the distribution statistics ``phi``) is the ACER
policy-gradient estimate ``g`` of one state. Every weight and advantage is a constant (detached).

Notation (Wang et al., 2017, arXiv:1611.01224), one row per state ``x_t``:

==========================================  ==============================  ========
paper                                       code                            where
==========================================  ==============================  ========
rho_t = pi(a_t|x_t) / mu(a_t|x_t)           ``importance_ratio``            eq. 3
min(c, rho_t)                               ``truncated_weight``            eq. 9
[1 - c / rho_t(a)]_+                        ``correction_weight``           eq. 9
Q^ret(x_t, a_t) - V(x_t)                    ``q_ret - values``              eq. 9
Q(x_t, a) - V(x_t), exact sum over a        ``q_values - values``           eq. 9
Q^opc(x_t, a_t) - V(x_t)                    ``q_opc - values``              eq. 16
a'_t ~ pi(.|x_t), rho'_t, Q~(x_t, a'_t)     ``*_sampled``                   eq. 16
grad_phi log pi(a|x_t)                      ``log_prob_grad_*``             eq. 16
k draws a'_{t,j} ~ pi(.|x_t), mean over j   leading ``k`` of ``*_sampled``  eq. 16 (k = 1)
==========================================  ==============================  ========
"""

from typing import NamedTuple

import torch as th

from sb3_acer.targets import importance_ratio


class PolicySurrogate(NamedTuple):
    """Per-row surrogate objectives: ``truncated + correction`` has gradient ``g`` (eq. 9 / 16)."""

    truncated: th.Tensor
    correction: th.Tensor
    truncated_weight: th.Tensor


def discrete_policy_surrogate(
    log_probs: th.Tensor,
    behaviour_log_probs: th.Tensor,
    actions: th.Tensor,
    q_ret: th.Tensor,
    q_values: th.Tensor,
    truncation_clip: float,
) -> PolicySurrogate:
    """
    Discrete ACER policy gradient with the exact-sum bias correction (eq. 9)::

        g = min(c, rho_t) grad log pi(a_t) (Q^ret_t - V_t)
          + sum_a [1 - c / rho_t(a)]_+ pi(a) grad log pi(a) (Q(x_t, a) - V_t)

    with ``V_t = sum_a pi(a) Q(x_t, a)``.

    :param log_probs: ``log pi(.|x_t)``, ``(N, n_actions)``, carries the gradient
    :param behaviour_log_probs: ``log mu(.|x_t)``, ``(N, n_actions)``
    :param actions: taken actions ``a_t``, ``(N,)`` (integers)
    :param q_ret: Retrace targets, ``(N,)``
    :param q_values: ``Q(x_t, .)``, ``(N, n_actions)``
    :param truncation_clip: ``c`` >= 0
    :return: per-row surrogates ``(N,)`` and the truncated weights ``min(c, rho_t)``
    """
    actions = actions.long().view(-1, 1)
    probs = log_probs.detach().exp()
    q_values = q_values.detach()
    values = (probs * q_values).sum(dim=-1)
    ratios = importance_ratio(log_probs, behaviour_log_probs)  # (N, n_actions)
    truncated_weight = th.clamp(ratios.gather(1, actions).squeeze(1), max=truncation_clip)
    log_prob_taken = log_probs.gather(1, actions).squeeze(1)
    truncated = truncated_weight * log_prob_taken * (q_ret.detach() - values)
    # [1 - c / rho]_+ = [(rho - c) / rho]_+ ; c / rho stays finite since rho is clamped in log space
    correction_weight = th.clamp(1.0 - truncation_clip / ratios, min=0.0) * probs
    correction = (correction_weight * log_probs * (q_values - values.unsqueeze(1))).sum(dim=-1)
    return PolicySurrogate(truncated, correction, truncated_weight)


def discrete_log_prob_gradient(
    log_probs: th.Tensor,
    behaviour_log_probs: th.Tensor,
    actions: th.Tensor,
    q_ret: th.Tensor,
    q_values: th.Tensor,
    truncation_clip: float,
) -> tuple[PolicySurrogate, th.Tensor]:
    """
    :func:`discrete_policy_surrogate` and, in closed form, the gradient ``G`` of each row's ``truncated + correction``
    w.r.t. the log-probabilities ``log pi(a)`` taken as independent coordinates::

        G(a) = min(c, rho_t) 1[a = a_t] (Q^ret_t - V_t) + [1 - c / rho_t(a)]_+ pi(a) (Q(x_t, a) - V_t)

    The gradient w.r.t. the logits is ``G(a) - pi(a) sum_b G(b)`` (``CategoricalLogits.logits_gradient``), the one
    w.r.t. the probability vector ``G(a) / pi(a)`` (:func:`sb3_acer.trust_region.probability_trust_region`).
    :func:`discrete_policy_surrogate` with autograd is the reference it is tested against.

    :param log_probs: ``log pi(.|x_t)``, ``(N, n_actions)``
    :param behaviour_log_probs: ``log mu(.|x_t)``, ``(N, n_actions)``
    :param actions: taken actions ``a_t``, ``(N,)`` (integers)
    :param q_ret: Retrace targets, ``(N,)``
    :param q_values: ``Q(x_t, .)``, ``(N, n_actions)``
    :param truncation_clip: ``c`` >= 0
    :return: the per-row surrogates (no gradient) and ``G``, ``(N, n_actions)``
    """
    with th.no_grad():
        actions = actions.long().view(-1, 1)
        probs = log_probs.exp()
        values = (probs * q_values).sum(dim=-1, keepdim=True)  # (N, 1)
        ratios = importance_ratio(log_probs, behaviour_log_probs)  # (N, n_actions)
        truncated_weight = th.clamp(ratios.gather(1, actions), max=truncation_clip)  # (N, 1)
        truncated_grad = truncated_weight * (q_ret.reshape(-1, 1) - values)  # d truncated / d log pi(a_t), (N, 1)
        # [1 - c / rho]_+ pi(a) (Q(x_t, a) - V_t) = d correction / d log pi(a), (N, n_actions)
        correction_grad = th.clamp(1.0 - truncation_clip / ratios, min=0.0) * probs * (q_values - values)
        truncated = truncated_grad.squeeze(1) * log_probs.gather(1, actions).squeeze(1)
        correction = (correction_grad * log_probs).sum(dim=-1)
        log_prob_grad = correction_grad.scatter_add(1, actions, truncated_grad)  # G, (N, n_actions)
    return PolicySurrogate(truncated, correction, truncated_weight.squeeze(1)), log_prob_grad


def continuous_policy_surrogate(
    log_prob_taken: th.Tensor,
    behaviour_log_prob_taken: th.Tensor,
    q_opc: th.Tensor,
    log_prob_sampled: th.Tensor,
    behaviour_log_prob_sampled: th.Tensor,
    q_sampled: th.Tensor,
    values: th.Tensor,
    truncation_clip: float,
) -> PolicySurrogate:
    """
    Continuous ACER policy gradient with the sampled bias correction (eq. 16)::

        g = min(c, rho_t) grad log pi(a_t) (Q^opc_t - V_t)
          + [1 - c / rho'_t]_+ (Q~(x_t, a'_t) - V_t) grad log pi(a'_t),    a'_t ~ pi(.|x_t)

    The paper draws one ``a'_t`` per state. Given ``k`` of them (the ``*_sampled`` arguments with a leading dimension
    ``k``), the correction term is the mean of the ``k`` one-sample terms: the same expectation, ``k`` times less
    variance from the draw of ``a'``.

    :param log_prob_taken: ``log pi(a_t|x_t)``, ``(N,)``, carries the gradient
    :param behaviour_log_prob_taken: ``log mu(a_t|x_t)``, ``(N,)``
    :param q_opc: Q_opc targets, ``(N,)``
    :param log_prob_sampled: ``log pi(a'_t|x_t)``, ``(N,)``, or ``(k, N)`` for ``k`` draws, carries the gradient
    :param behaviour_log_prob_sampled: ``log mu(a'_t|x_t)``, ``(N,)`` or ``(k, N)``
    :param q_sampled: ``Q~(x_t, a'_t)``, ``(N,)`` or ``(k, N)``
    :param values: ``V(x_t)``, ``(N,)``
    :param truncation_clip: ``c`` >= 0
    :return: per-row surrogates ``(N,)`` and the truncated weights ``min(c, rho_t)``
    """
    values = values.detach()
    truncated_weight = th.clamp(importance_ratio(log_prob_taken, behaviour_log_prob_taken), max=truncation_clip)
    truncated = truncated_weight * log_prob_taken * (q_opc.detach() - values)
    log_prob_sampled, behaviour_log_prob_sampled, q_sampled = _with_sample_dim(
        log_prob_taken, log_prob_sampled, behaviour_log_prob_sampled, q_sampled
    )  # (N,) -> (1, N); (k, N) as they are
    ratio_sampled = importance_ratio(log_prob_sampled, behaviour_log_prob_sampled)
    correction_weight = th.clamp(1.0 - truncation_clip / ratio_sampled, min=0.0)
    # (k, N) -> (N,): the mean of the k one-sample corrections
    correction = (correction_weight * log_prob_sampled * (q_sampled.detach() - values)).mean(dim=0)
    return PolicySurrogate(truncated, correction, truncated_weight)


def continuous_policy_gradient(
    log_prob_taken: th.Tensor,
    behaviour_log_prob_taken: th.Tensor,
    q_opc: th.Tensor,
    log_prob_sampled: th.Tensor,
    behaviour_log_prob_sampled: th.Tensor,
    q_sampled: th.Tensor,
    values: th.Tensor,
    truncation_clip: float,
    log_prob_grad_taken: th.Tensor,
    log_prob_grad_sampled: th.Tensor,
) -> tuple[PolicySurrogate, th.Tensor]:
    """
    :func:`continuous_policy_surrogate` and, in closed form (no autograd), the gradient ``g`` of each row's
    ``truncated + correction`` w.r.t. the statistics ``phi``, from the gradients of the two log-densities::

        g = min(c, rho_t) (Q^opc_t - V_t) grad log pi(a_t) + [1 - c / rho'_t]_+ (Q~(x_t, a'_t) - V_t) grad log pi(a'_t)

    with the second term averaged over the ``k`` draws of ``a'_t`` when there are ``k``.
    :func:`continuous_policy_surrogate` with autograd is the reference it is tested against.

    :param log_prob_taken: ``log pi(a_t|x_t)``, ``(N,)``
    :param behaviour_log_prob_taken: ``log mu(a_t|x_t)``, ``(N,)``
    :param q_opc: Q_opc targets, ``(N,)``
    :param log_prob_sampled: ``log pi(a'_t|x_t)``, ``(N,)``, or ``(k, N)`` for ``k`` draws
    :param behaviour_log_prob_sampled: ``log mu(a'_t|x_t)``, ``(N,)`` or ``(k, N)``
    :param q_sampled: ``Q~(x_t, a'_t)``, ``(N,)`` or ``(k, N)``
    :param values: ``V(x_t)``, ``(N,)``
    :param truncation_clip: ``c`` >= 0
    :param log_prob_grad_taken: ``grad_phi log pi(a_t|x_t)``, ``(N, p)``
    :param log_prob_grad_sampled: ``grad_phi log pi(a'_t|x_t)``, ``(N, p)`` or ``(k, N, p)``
    :return: the per-row surrogates (no gradient) and ``g``, ``(N, p)``
    """
    with th.no_grad():
        values = values.detach()
        truncated_weight = th.clamp(importance_ratio(log_prob_taken, behaviour_log_prob_taken), max=truncation_clip)
        taken_coef = truncated_weight * (q_opc.detach() - values)  # d truncated / d log pi(a_t), (N,)
        log_prob_sampled, behaviour_log_prob_sampled, q_sampled, log_prob_grad_sampled = _with_sample_dim(
            log_prob_taken, log_prob_sampled, behaviour_log_prob_sampled, q_sampled, log_prob_grad_sampled
        )  # (N,) -> (1, N) and (N, p) -> (1, N, p); with k samples as they are
        ratio_sampled = importance_ratio(log_prob_sampled, behaviour_log_prob_sampled)
        # d correction / d log pi(a'_{t,j}), the mean over j taken below, (k, N)
        sampled_coef = th.clamp(1.0 - truncation_clip / ratio_sampled, min=0.0) * (q_sampled.detach() - values)
        surrogate = PolicySurrogate(
            taken_coef * log_prob_taken.detach(), (sampled_coef * log_prob_sampled).mean(dim=0), truncated_weight
        )
        correction_grad = (sampled_coef.unsqueeze(-1) * log_prob_grad_sampled).mean(dim=0)  # (k, N, p) -> (N, p)
        grad = taken_coef.unsqueeze(-1) * log_prob_grad_taken + correction_grad
    return surrogate, grad


def _with_sample_dim(log_prob_taken: th.Tensor, *sampled: th.Tensor) -> tuple[th.Tensor, ...]:
    """
    :param log_prob_taken: ``(N,)``, the shape of one draw per state
    :param sampled: the ``*_sampled`` arguments, each for one draw per state (``(N,)``, ``(N, p)``) or for ``k``
        draws per state (``(k, N)``, ``(k, N, p)``)
    :return: the same tensors, each with the leading sample dimension ``k`` (``1`` added for one draw)
    """
    if sampled[0].dim() == log_prob_taken.dim():
        return tuple(tensor.unsqueeze(0) for tensor in sampled)
    if sampled[0].dim() != log_prob_taken.dim() + 1:
        raise ValueError(f"log_prob_sampled must have shape (N,) or (k, N), got {tuple(sampled[0].shape)}")
    return sampled

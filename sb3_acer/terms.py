"""
The action-space specific terms of one ACER update: what Algorithms 2 (Discrete) and 3 (Box) feed the pure pieces of
:mod:`sb3_acer.targets` and :mod:`sb3_acer.surrogates` from a replayed or on-policy batch, and the critic loss.

``ACER._update`` chooses :func:`discrete_terms` or :func:`continuous_terms` once, from the action space; both take the
batch's forward pass (``stats_all``, ``latent_all``: one row per step of the segments, then the bootstrap and the
terminal observations, ``T * B + B + K`` rows) and return an :class:`UpdateTerms`, one row per state (``N = T * B``).

Notation (Wang et al., 2017, arXiv:1611.01224):

==================================  ======================  ===================================
paper                               code                    where
==================================  ======================  ===================================
V(x_{t+1})                          ``next_state_values``   bootstrap value (0 if terminated)
Q(x_t, a_t), Q~(x_t, a_t)           ``q_taken``             Algorithm 2 / eq. 13 (SDN)
Q^ret                               ``q_ret``               eq. 5
Q^opc                               ``q_opc``               eq. 21 (continuous policy gradient)
c_t = min(1, rho_t^(1/d))           ``traces``              eq. 5, Algorithm 3 (d = 1: discrete)
a'_t ~ pi(.|x_t) (k of them)        ``sampled``             eq. 16 (bias correction samples)
u_1..u_n ~ pi(.|x_t)                ``sdn_samples``         eq. 13 (SDN average advantage)
(Q^ret - Q~)^2 + (V_target - V)^2   ``critic_loss``         eq. 14, Algorithm 3
==================================  ======================  ===================================
"""

from typing import NamedTuple

import torch as th
from torch.nn import functional as F

from sb3_acer.buffers import TrajectorySamples
from sb3_acer.critics import QCritic, StochasticDuelingCritic
from sb3_acer.distributions import CategoricalLogits, DiagGaussian
from sb3_acer.policies import ACERPolicy
from sb3_acer.surrogates import PolicySurrogate, continuous_policy_gradient, discrete_log_prob_gradient
from sb3_acer.targets import (
    log_importance_ratio,
    ratio_from_log,
    retrace_and_opc_targets,
    retrace_targets,
    retrace_traces,
)


class UpdateTerms(NamedTuple):
    """The action-space specific terms of an update, one row per state (``N = T * B``)."""

    surrogate: PolicySurrogate  # per-state truncated and correction objectives, (N,) each
    surrogate_grad: th.Tensor  # their gradient w.r.t. phi, (N, p)
    q_taken: th.Tensor  # Q(x_t, a_t) (Box: Q~), with the critic's gradient, (N,)
    q_ret: th.Tensor  # Retrace targets, (N,)
    critic_loss: th.Tensor  # scalar
    ratio: th.Tensor  # rho_t, (N,)
    log_prob_grad: th.Tensor | None = None  # Discrete: the surrogates' gradient w.r.t. log pi as coordinates, (N, n)


def next_state_values(values_all: th.Tensor, batch: TrajectorySamples) -> th.Tensor:
    """
    ``V(x_{t+1})`` of every step: 0 where the episode terminated, V of the terminal observation
    where it was truncated, else V of the next row (the bootstrap observation at ``t = T - 1``).

    :param values_all: V of every row of the batch, ``(T * B + B + K,)``
    :return: ``(T, B)``
    """
    values, bootstrap_values, terminal_values = batch.split_rows(values_all)
    # (T, B): rows 1..T-1 followed by the bootstrap row
    next_values = th.cat([values[1:], bootstrap_values.unsqueeze(0)], dim=0)
    if batch.truncated_index.numel() > 0:  # (T, B) -> (T * B,) flat rows of the truncated steps
        next_values.view(-1).index_put_((batch.truncated_index,), terminal_values)
    return next_values * (1.0 - batch.terminated)


def episode_ends(batch: TrajectorySamples) -> th.Tensor:
    """
    1.0 where the episode ended at step ``t``, terminated or truncated: where the Retrace traces are cut.

    :param batch: the segments
    :return: ``(T, B)``
    """
    return th.clamp(batch.terminated + batch.truncated, max=1.0)


def discrete_terms(
    policy: ACERPolicy,
    batch: TrajectorySamples,
    phi: th.Tensor,
    stats_all: th.Tensor,
    latent_all: th.Tensor,
    gamma: float,
    truncation_clip: float,
    n_sdn_samples: int,
    n_correction_samples: int,
) -> UpdateTerms:
    """
    Algorithm 2: Retrace with ``min(1, rho)`` traces, eq. 9 surrogate and its closed-form gradient, Q loss.

    :param policy: the ACER policy (its distribution and critic)
    :param batch: the segments, time-major ``(T, B)``
    :param phi: the policy statistics of the ``T * B`` states, detached, ``(T * B, p)``
    :param stats_all: the policy statistics of every row, ``(T * B + B + K, p)``
    :param latent_all: the critic's latent features of every row, ``(T * B + B + K, latent_dim)``
    :param gamma: discount factor
    :param truncation_clip: importance-weight truncation ``c`` (eq. 9)
    :param n_sdn_samples: SDN samples ``n`` (eq. 13; Box actions only)
    :param n_correction_samples: draws ``k`` of ``a'_t`` for the bias correction (eq. 16; Box actions only)
    :return: the terms
    """
    n_steps, n_seg = batch.rewards.shape
    n_rows = batch.n_rows
    critic = policy.critic
    assert isinstance(critic, QCritic) and isinstance(policy.distribution, CategoricalLogits)
    q_all = critic(latent_all)  # (T * B + B + K, n_actions)
    q_values = q_all[:n_rows]
    with th.no_grad():
        values_all = (F.softmax(stats_all, dim=-1) * q_all).sum(dim=-1)  # V = sum_a pi(a) Q(x, a)
    actions = batch.actions.flatten().long()  # (T, B) -> (T * B,)
    taken = actions.unsqueeze(1)  # (T * B, 1)
    behaviour_log_probs = batch.behaviour_stats.reshape(n_rows, -1)  # (T, B, n_actions) -> (T * B, n_actions)
    log_probs = F.log_softmax(phi, dim=-1)
    q_taken = q_values.gather(1, taken).squeeze(1)
    log_ratio = log_importance_ratio(log_probs.gather(1, taken), behaviour_log_probs.gather(1, taken)).squeeze(1)
    ratio = ratio_from_log(log_ratio)
    q_ret = retrace_targets(
        batch.rewards,
        next_state_values(values_all, batch),
        q_taken.detach().view(n_steps, n_seg),
        retrace_traces(log_ratio).view(n_steps, n_seg),  # min(1, rho), from the unclamped log-ratio
        episode_ends(batch),
        gamma,
    ).flatten()
    surrogate, log_prob_grad = discrete_log_prob_gradient(
        log_probs, behaviour_log_probs, actions, q_ret, q_values.detach(), truncation_clip
    )
    surrogate_grad = policy.distribution.logits_gradient(phi, log_prob_grad)  # (T * B, n_actions), w.r.t. the logits
    critic_loss = 0.5 * F.mse_loss(q_taken, q_ret)
    return UpdateTerms(surrogate, surrogate_grad, q_taken, q_ret, critic_loss, ratio, log_prob_grad)


def continuous_terms(
    policy: ACERPolicy,
    batch: TrajectorySamples,
    phi: th.Tensor,
    stats_all: th.Tensor,
    latent_all: th.Tensor,
    gamma: float,
    truncation_clip: float,
    n_sdn_samples: int,
    n_correction_samples: int,
) -> UpdateTerms:
    """
    Algorithm 3: Retrace with ``min(1, rho^(1/d))`` traces, Q_opc, eq. 16 surrogate and its gradient, eq. 14 critic.

    :param policy: the ACER policy (its distribution and critic)
    :param batch: the segments, time-major ``(T, B)``
    :param phi: the policy statistics of the ``T * B`` states, detached, ``(T * B, p)``
    :param stats_all: the policy statistics of every row, ``(T * B + B + K, p)``
    :param latent_all: the critic's latent features of every row, ``(T * B + B + K, latent_dim)``
    :param gamma: discount factor
    :param truncation_clip: importance-weight truncation ``c`` (eq. 9)
    :param n_sdn_samples: SDN samples ``n`` (eq. 13; Box actions only)
    :param n_correction_samples: draws ``k`` of ``a'_t`` for the bias correction (eq. 16; Box actions only)
    :return: the terms
    """
    n_steps, n_seg = batch.rewards.shape
    n_rows = batch.n_rows
    distribution, critic = policy.distribution, policy.critic
    assert isinstance(distribution, DiagGaussian) and isinstance(critic, StochasticDuelingCritic)
    actions = batch.actions.reshape(n_rows, -1)  # (T, B, d) -> (T * B, d)
    behaviour_stats = batch.behaviour_stats.reshape(n_rows, -1)  # (T, B, 2d) -> (T * B, 2d)
    sampled = distribution.sample(phi, n_correction_samples)  # a'_{t,j} ~ pi(.|x_t), (k, T * B, d)
    sdn_samples = distribution.sample(phi, n_sdn_samples)  # u_i ~ pi(.|x_t), (n, T * B, d)
    # the taken and the sampled actions together, for Q~ and each per-state function below: (1 + k, T * B, d)
    taken_and_sampled = th.cat([actions.unsqueeze(0), sampled])
    q_tilde, values = critic(latent_all[:n_rows], taken_and_sampled, sdn_samples)  # Q~ (1 + k, T * B), V (T * B,)
    q_taken, q_sampled = q_tilde[0], q_tilde[1:]  # (T * B,), (k, T * B)
    with th.no_grad():
        extra_values = critic.values(None, latent_all[n_rows:])  # (B + K,)
    # (1 + k, T * B, d) -> (1 + k, T * B): the taken action's row, then the k sampled ones'
    log_probs = distribution.log_prob(phi, taken_and_sampled)
    log_prob_taken, log_prob_sampled = log_probs[0], log_probs[1:]
    behaviour_log_probs = distribution.behaviour_log_prob(behaviour_stats, taken_and_sampled)
    behaviour_log_prob_taken, behaviour_log_prob_sampled = behaviour_log_probs[0], behaviour_log_probs[1:]
    log_prob_grads = distribution.log_prob_gradient(phi, taken_and_sampled)  # (1 + k, T * B, p)
    log_prob_grad_taken, log_prob_grad_sampled = log_prob_grads[0], log_prob_grads[1:]
    log_ratio = log_importance_ratio(log_prob_taken, behaviour_log_prob_taken)
    ratio = ratio_from_log(log_ratio)
    next_values = next_state_values(th.cat([values.detach(), extra_values]), batch)
    ends = episode_ends(batch)
    q_taken_tb = q_taken.detach().view(n_steps, n_seg)
    # min(1, rho^(1/d)) from the unclamped log-ratio: a clamped one would put a floor exp(-20/d) under the traces
    traces = retrace_traces(log_ratio, distribution.action_dim).view(n_steps, n_seg)
    q_ret, q_opc = retrace_and_opc_targets(batch.rewards, next_values, q_taken_tb, traces, ends, gamma)
    surrogate, surrogate_grad = continuous_policy_gradient(
        log_prob_taken,
        behaviour_log_prob_taken,
        q_opc,
        log_prob_sampled,
        behaviour_log_prob_sampled,
        q_sampled,
        values,
        truncation_clip,
        log_prob_grad_taken,
        log_prob_grad_sampled,
    )
    # eq. 14: (Q^ret - Q~) grad Q~ + min(1, rho) (Q^ret - Q~) grad V (the clamped rho is exact to exp(-20) here)
    value_target = (th.clamp(ratio, max=1.0) * (q_ret - q_taken) + values).detach()
    critic_loss = 0.5 * (F.mse_loss(q_taken, q_ret) + F.mse_loss(values, value_target))
    return UpdateTerms(surrogate, surrogate_grad, q_taken, q_ret, critic_loss, ratio)

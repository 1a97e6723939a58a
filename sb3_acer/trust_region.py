"""
Pure functions for ACER's efficient trust-region step (Section 3.3, eq. 11-12).

Notation (Wang et al., 2017, arXiv:1611.01224), all tensors row-wise ``(N, p)``, one row per
state ``x_t`` and ``p`` the number of distribution statistics ``phi``:

===============================================  ==============  ==============
paper                                            code            where
===============================================  ==============  ==============
g = grad_phi of the ACER objective               ``g``           eq. 9-10 (ascent direction)
k = grad_phi KL[f(.|phi_avg) || f(.|phi)]        ``k``           eq. 11
delta                                            ``delta``       eq. 11
z* = g - max(0, (k.g - delta) / ||k||^2) k       return value    eq. 12
phi = pi(.|x), the probability vector            ``probs``       Section 3.3 (discrete example)
G = grad_{log pi} of the objective               ``log_prob_grad``
g = G / pi (phi = pi)                            ``g``           eq. 9-10
k = -pi_avg / pi (phi = pi)                      ``k``           eq. 11
===============================================  ==============  ==============

Which statistics ``phi`` the projection acts on changes what ``delta`` means. :func:`trust_region_projection` acts on
whatever ``phi`` the distribution family has (:mod:`sb3_acer.distributions`: the logits of a Categorical, the mean
and log-std of a Gaussian). :func:`probability_trust_region` acts on the probability vector of a Categorical, the
paper's discrete example and OpenAI Baselines' choice, where ``k = -pi_avg / pi`` has a norm of order 1 or more
(on the logits ``k = pi - pi_avg`` vanishes as pi nears its average, and ``delta = 1`` rarely binds).
"""

import torch as th


def trust_region_projection(g: th.Tensor, k: th.Tensor, delta: float) -> th.Tensor:
    """
    Closed-form solution of ``min_z 0.5 ||g - z||^2  s.t.  k . z <= delta``, row by row (eq. 12).

    Rows where ``||k|| = 0`` (the policy equals the average policy) are returned unchanged.

    :param g: ascent directions w.r.t. the distribution statistics, ``(N, p)``
    :param k: gradients of the KL to the average policy w.r.t. the same statistics, ``(N, p)``
    :param delta: trust-region radius, > 0
    :return: the projected directions ``z``, ``(N, p)``; ``k . z <= delta`` holds in every row
    """
    if delta <= 0:
        raise ValueError(f"delta must be > 0, got {delta}")
    if g.shape != k.shape:
        raise ValueError(f"g and k must have one shape, got {tuple(g.shape)} and {tuple(k.shape)}")
    k_dot_g = (k * g).sum(dim=-1, keepdim=True)
    k_norm_sq = (k * k).sum(dim=-1, keepdim=True)
    scale = th.where(
        k_norm_sq > 0,
        th.clamp((k_dot_g - delta) / k_norm_sq.clamp_min(th.finfo(k.dtype).tiny), min=0.0),
        th.zeros_like(k_norm_sq),
    )
    return g - scale * k


#: Bound on |log pi_avg - log pi| and on |log G - log pi| in :func:`probability_trust_region` (in float64, so that
#: ``k = -pi_avg / pi``, ``g = G / pi`` and their squares stay finite; only rows already far outside the region reach it)
LOG_PROBABILITY_RATIO_BOUND = 150.0


def probability_coordinates(
    log_prob_grad: th.Tensor, log_probs: th.Tensor, average_log_probs: th.Tensor
) -> tuple[th.Tensor, th.Tensor]:
    """
    ``g = G / pi`` and ``k = -pi_avg / pi``, the gradient and the KL gradient w.r.t. the probability vector, in float64,
    the ratios taken in log space and bounded by ``exp(LOG_PROBABILITY_RATIO_BOUND)``.

    :param log_prob_grad: ``G``, ``(N, n_actions)``
    :param log_probs: ``log pi``, ``(N, n_actions)``
    :param average_log_probs: ``log pi_avg``, ``(N, n_actions)``
    :return: ``g`` and ``k``, ``(N, n_actions)`` each (float64)
    """
    log_p, log_p_avg, grad = log_probs.double(), average_log_probs.double(), log_prob_grad.double()
    bound = LOG_PROBABILITY_RATIO_BOUND
    g = th.sign(grad) * th.exp(th.clamp(th.log(grad.abs()) - log_p, max=bound))
    k = -th.exp(th.clamp(log_p_avg - log_p, max=bound))
    return g, k


def probability_trust_region(
    log_prob_grad: th.Tensor, log_probs: th.Tensor, average_log_probs: th.Tensor, delta: float
) -> tuple[th.Tensor, th.Tensor]:
    """
    Eq. 12 on the probability vector ``phi = pi(.|x)`` of a Categorical policy, returned as the step on the logits.

    With ``G`` the gradient of the objective w.r.t. the log-probabilities (as independent coordinates), the gradient
    w.r.t. the probabilities is ``g = G / pi`` and the KL gradient ``k = grad_pi KL[pi_avg || pi] = -pi_avg / pi``;
    ``z = trust_region_projection(g, k, delta)`` is back-propagated through ``pi = softmax(logits)``, so the logits
    receive ``pi * z - pi * (pi . z)``. Where the region does not bind this is ``G - pi sum(G)``, the logits gradient.
    Computed in float64; the ratios ``G / pi`` and ``pi_avg / pi`` are taken in log space, bounded by
    ``exp(LOG_PROBABILITY_RATIO_BOUND)``.

    :param log_prob_grad: ``G``, ``(N, n_actions)``
    :param log_probs: ``log pi``, ``(N, n_actions)``
    :param average_log_probs: ``log pi_avg``, ``(N, n_actions)``
    :param delta: trust-region radius, > 0
    :return: the step on the logits ``(N, n_actions)`` (dtype of ``log_probs``) and whether the region bound in each
        row, ``(N,)``
    """
    if log_prob_grad.shape != log_probs.shape or average_log_probs.shape != log_probs.shape:
        raise ValueError(
            "log_prob_grad, log_probs and average_log_probs must have one shape, got "
            f"{tuple(log_prob_grad.shape)}, {tuple(log_probs.shape)} and {tuple(average_log_probs.shape)}"
        )
    with th.no_grad():
        # g = G / pi = sign(G) exp(log|G| - log pi), k = -exp(log pi_avg - log pi): bounded in log space
        g, k = probability_coordinates(log_prob_grad, log_probs, average_log_probs)
        z = trust_region_projection(g, k, delta)
        active = (k * g).sum(dim=-1) > delta
        probs = log_probs.double().exp()
        # back through pi = softmax(logits): J^T z = pi * z - pi (pi . z)
        logits_step = probs * z - probs * (probs * z).sum(dim=-1, keepdim=True)
        return logits_step.to(log_probs.dtype), active

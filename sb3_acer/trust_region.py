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
===============================================  ==============  ==============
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

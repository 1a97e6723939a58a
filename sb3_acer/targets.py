"""
Pure functions for ACER's value targets: importance ratios and Retrace / Q_opc.

Notation (Wang et al., 2017, arXiv:1611.01224), all tensors time-major ``(T, B)``:

================================  ==========================  ===========================
paper                             code                        where
================================  ==========================  ===========================
log rho_t                         ``log_importance_ratio``    eq. 3, unclamped
rho_t = pi(a_t|x_t)/mu(a_t|x_t)   ``importance_ratio``,       eq. 3, log-ratio clamped
                                  ``ratio_from_log``
rho_bar_t = min(c, rho_t)         ``min(c, rho)``             eq. 7-9 (truncated weight)
c_t (trace) = min(1, rho_t)       ``retrace_traces``          eq. 5, discrete (d = 1)
c_t = min(1, rho_t ** (1/d))      ``retrace_traces``          Algorithm 3, continuous
Q^ret(x_t, a_t)                   ``retrace_targets``         eq. 5
Q^opc(x_t, a_t)                   ``retrace_targets``, unit   eq. 21 (traces all ones)
                                  traces
Q^ret and Q^opc together          ``retrace_and_opc_targets`` eq. 5 and 21, one pass
V(x_{t+1})                        ``next_values``             bootstrap value
Q(x_t, a_t) or Q~(x_t, a_t)       ``q_taken``                 critic at the taken action
================================  ==========================  ===========================
"""

import torch as th

#: Log-ratios are clamped to [-LOG_RATIO_CLAMP, LOG_RATIO_CLAMP] before ``exp``, so that
#: rho, c / rho and products with them stay finite even for near-deterministic policies.
LOG_RATIO_CLAMP = 20.0


def log_importance_ratio(log_prob: th.Tensor, behaviour_log_prob: th.Tensor) -> th.Tensor:
    """
    Log importance ratio ``log pi(a|x) - log mu(a|x)``, unclamped and without gradient.

    :param log_prob: ``log pi(a|x)`` (any shape)
    :param behaviour_log_prob: ``log mu(a|x)`` (same shape)
    :return: ``log rho``, same shape
    """
    return (log_prob - behaviour_log_prob).detach()


def importance_ratio(log_prob: th.Tensor, behaviour_log_prob: th.Tensor) -> th.Tensor:
    """
    Importance ratio ``pi(a|x) / mu(a|x)`` computed in log space.

    The log-ratio is clamped to ``[-LOG_RATIO_CLAMP, LOG_RATIO_CLAMP]`` before the exponential,
    never the probabilities: a near-deterministic policy gives a large but finite ratio, not NaN.
    The clamp is harmless where the ratio is only used through ``min(c, rho)`` or ``[1 - c / rho]_+``
    (``c`` is far inside ``[exp(-20), exp(20)]``: above the clamp both are ``c`` and ``1 - c / rho``
    to within ``c * exp(-20)``, below it both are 0 to within ``exp(-20)``) or ``min(1, rho)``.
    It is *not* harmless under a root: ``rho ** (1/d)`` of a clamped ratio is at least ``exp(-20/d)``,
    so :func:`retrace_traces` takes the unclamped :func:`log_importance_ratio`.

    :param log_prob: ``log pi(a|x)`` (any shape)
    :param behaviour_log_prob: ``log mu(a|x)`` (same shape)
    :return: the ratio ``rho``, same shape, no gradient
    """
    return ratio_from_log(log_importance_ratio(log_prob, behaviour_log_prob))


def ratio_from_log(log_ratio: th.Tensor) -> th.Tensor:
    """
    ``rho = exp(log rho)`` with the log-ratio clamped to ``[-LOG_RATIO_CLAMP, LOG_RATIO_CLAMP]``: the ratio of
    :func:`importance_ratio` from a log-ratio already computed (see there for when the clamp is harmless).

    :param log_ratio: ``log rho`` (any shape), from :func:`log_importance_ratio`
    :return: the ratio ``rho``, same shape
    """
    return th.exp(log_ratio.clamp(-LOG_RATIO_CLAMP, LOG_RATIO_CLAMP))


def retrace_traces(log_ratio: th.Tensor, action_dim: int = 1) -> th.Tensor:
    """
    Retrace trace coefficients: ``min(1, rho)`` (discrete, eq. 5) or ``min(1, rho ** (1/d))``
    (continuous, Algorithm 3, with ``d`` the number of action dimensions), computed as
    ``exp(min(0, log rho / d))`` from the *unclamped* log-ratio: no floor however small rho is.

    :param log_ratio: ``log rho`` (any shape), unclamped (:func:`log_importance_ratio`)
    :param action_dim: ``d``; 1 for discrete actions
    :return: the traces, same shape
    """
    if action_dim < 1:
        raise ValueError(f"action_dim must be >= 1, got {action_dim}")
    return th.exp(th.clamp(log_ratio / action_dim, max=0.0))


def retrace_targets(
    rewards: th.Tensor,
    next_values: th.Tensor,
    q_taken: th.Tensor,
    traces: th.Tensor,
    ends: th.Tensor,
    gamma: float,
) -> th.Tensor:
    """
    Retrace targets (eq. 5, the backward loop of Algorithms 2 and 3) over a segment:

    ``q_ret[t] = rewards[t] + gamma * next_values[t]
    + gamma * (1 - ends[t]) * traces[t+1] * (q_ret[t+1] - q_taken[t+1])``

    with no correction term at ``t = T - 1``. With ``traces`` all ones this is Q_opc (eq. 21).

    :param rewards: ``r_t``, shape ``(T, B)``
    :param next_values: ``V(x_{t+1})``: 0 where the episode terminated at ``t``, V of the terminal
        observation where it was truncated at ``t``, V of the next observation otherwise; ``(T, B)``
    :param q_taken: ``Q(x_t, a_t)`` (continuous: ``Q~(x_t, a_t)``), ``(T, B)``
    :param traces: ``c_t``, ``(T, B)``
    :param ends: 1.0 where the episode ended (terminated or truncated) at ``t``, ``(T, B)``
    :param gamma: discount factor
    :return: the targets ``q_ret``, ``(T, B)``, without gradient
    """
    shapes = {t.shape for t in (rewards, next_values, q_taken, traces, ends)}
    if len(shapes) != 1 or rewards.dim() != 2:
        raise ValueError(f"retrace_targets expects tensors of one shape (T, B), got {sorted(map(tuple, shapes))}")
    with th.no_grad():
        one_step = rewards + gamma * next_values  # r_t + gamma V(x_{t+1}), (T, B)
        continues = gamma * (1.0 - ends)  # (T, B)
        # The recursion, on the correction term c_t = traces[t] * (q_ret[t] - q_taken[t]) (c_T = 0):
        #   q_ret[t] = one_step[t] + continues[t] * c_{t+1}
        #   c_t = traces[t] * (one_step[t] - q_taken[t]) + traces[t] * continues[t] * c_{t+1}
        # so that one tensor operation per step is left in the Python loop.
        offsets = (traces * (one_step - q_taken)).unbind()  # T rows (B,)
        factors = (traces * continues).unbind()  # T rows (B,)
        corrections = [th.zeros_like(rewards[0])]  # c_T, c_{T-1}, ..., c_1
        for step in range(rewards.shape[0] - 1, 0, -1):
            corrections.append(th.addcmul(offsets[step], factors[step], corrections[-1]))
        next_corrections = th.stack(corrections[::-1])  # c_{t+1} for t = 0..T-1, (T, B)
        return th.addcmul(one_step, continues, next_corrections)


def retrace_and_opc_targets(
    rewards: th.Tensor, next_values: th.Tensor, q_taken: th.Tensor, traces: th.Tensor, ends: th.Tensor, gamma: float
) -> tuple[th.Tensor, th.Tensor]:
    """
    ``Q^ret`` (eq. 5, with ``traces``) and ``Q^opc`` (eq. 21, unit traces) of the same segments, in one
    :func:`retrace_targets` pass over the two side by side.

    :param rewards: ``(T, B)``, and the same for ``next_values``, ``q_taken``, ``traces`` and ``ends``
    :param gamma: discount factor
    :return: ``Q^ret`` and ``Q^opc``, flat ``(T * B,)`` each
    """
    # (T, B) twice -> (T, 2B): the Retrace columns, then the same segments with unit traces
    both = retrace_targets(
        rewards.repeat(1, 2),
        next_values.repeat(1, 2),
        q_taken.repeat(1, 2),
        th.cat([traces, th.ones_like(traces)], dim=1),
        ends.repeat(1, 2),
        gamma,
    )
    q_ret, q_opc = both.chunk(2, dim=1)  # (T, 2B) -> (T, B) twice
    return q_ret.flatten(), q_opc.flatten()

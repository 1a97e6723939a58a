"""
Distribution families of ACER's policies: pure maths on the *distribution statistics* ``phi``.

The trust region (eq. 11-12) acts on ``phi``, so each family gives, besides densities and samples, the closed-form
gradients w.r.t. ``phi`` that the update needs (each tested against autograd of the function it differentiates):

==============================================  ================================  ========
paper                                           code                              where
==============================================  ================================  ========
phi (the statistics of f(.|phi))                ``stats``                         eq. 11
f(a|phi), log f(a|phi)                          ``log_prob``                      eq. 3
mu(a|x) as stored with each step                ``behaviour_statistics``          Alg. 1
H[f(.|phi)], grad_phi H                         ``entropy``, ``entropy_gradient`` eq. 9
KL[f(.|phi_avg) || f(.|phi)]                    ``kl``                            eq. 11
KL[mu(.|x) || f(.|phi)]                         ``behaviour_kl``                  (``target_kl``)
k = grad_phi KL[f(.|phi_avg) || f(.|phi)]       ``kl_gradient``                   eq. 11
grad_phi log f(a|phi) (Gaussian)                ``log_prob_gradient``             eq. 16
a ~ f(.|phi)                                    ``sample``                        eq. 16
==============================================  ================================  ========

* :class:`CategoricalLogits` (``spaces.Discrete``): ``phi`` are the logits, ``(N, n_actions)``; log-probabilities
  come from ``log_softmax``, so a near-deterministic policy never divides by a probability. mu is stored as the
  log-probabilities of every action.
* :class:`DiagGaussian` (``spaces.Box``, in the normalised action space ``[-1, 1]^d``): ``phi`` is the mean and a
  state-independent log-std ``(N, 2d)`` when the std is learned, the mean only ``(N, d)`` when it is fixed. The
  log-std is clamped to ``[LOG_STD_MIN, LOG_STD_MAX]``; gradients are 0 where the clamp is active, as autograd has
  it. mu is stored as the mean and the (clamped) log-std, ``(N, 2d)``.
"""

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_action_dim
from torch.nn import functional as F

#: Bounds of the Gaussian log-std, as in SB3's SAC: they keep densities and KLs finite.
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
_LOG_SQRT_2PI = 0.5 * float(np.log(2.0 * np.pi))


def gaussian_log_prob(actions: th.Tensor, mean: th.Tensor, log_std: th.Tensor) -> th.Tensor:
    """
    Diagonal Gaussian log-density, summed over the last dimension.

    :param actions: ``(..., d)``
    :param mean: ``(..., d)``
    :param log_std: ``(..., d)``
    :return: ``(...)``
    """
    return (-0.5 * ((actions - mean) * th.exp(-log_std)) ** 2 - log_std - _LOG_SQRT_2PI).sum(dim=-1)


def _gaussian_kl(mean_p: th.Tensor, log_std_p: th.Tensor, mean_q: th.Tensor, log_std_q: th.Tensor) -> th.Tensor:
    """
    ``KL[N(mean_p, std_p^2) || N(mean_q, std_q^2)]`` of diagonal Gaussians, summed over the last dimension.

    :param mean_p: ``(..., d)``
    :param log_std_p: ``(..., d)``
    :param mean_q: ``(..., d)``
    :param log_std_q: ``(..., d)``
    :return: ``(...)``
    """
    var_ratio = th.exp(2.0 * (log_std_p - log_std_q))
    mean_term = ((mean_p - mean_q) * th.exp(-log_std_q)) ** 2
    return (log_std_q - log_std_p + 0.5 * (var_ratio + mean_term - 1.0)).sum(dim=-1)


class CategoricalLogits:
    """
    Categorical distribution on the logits ``phi``, ``(N, n_actions)``.

    :param n_actions: number of discrete actions
    """

    def __init__(self, n_actions: int) -> None:
        self.n_actions = n_actions
        #: number of statistics of mu stored per step
        self.behaviour_dim = n_actions

    def statistics(self, action_out: th.Tensor, log_std: th.Tensor | None = None) -> th.Tensor:
        """
        :param action_out: output of the policy's last layer, ``(N, n_actions)``
        :param log_std: unused (no std)
        :return: ``phi``, the logits themselves
        """
        return action_out

    def behaviour_statistics(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``, ``(N, n_actions)``
        :return: what the replay stores of mu: the log-probabilities of every action, ``(N, n_actions)``
        """
        return F.log_softmax(stats, dim=-1)

    def log_probs(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``, ``(N, n_actions)``
        :return: ``log f(a|phi)`` of every action, ``(N, n_actions)``
        """
        return F.log_softmax(stats, dim=-1)

    def log_prob(self, stats: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``, ``(N, n_actions)``
        :param actions: integer actions, ``(N,)``
        :return: ``log f(a|phi)``, ``(N,)``
        """
        return F.log_softmax(stats, dim=-1).gather(-1, actions.long().unsqueeze(-1)).squeeze(-1)

    def behaviour_log_prob(self, behaviour_stats: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param behaviour_stats: stored log-probabilities of mu, ``(N, n_actions)``
        :param actions: integer actions, ``(N,)``
        :return: ``log mu(a|x)``, ``(N,)``
        """
        return behaviour_stats.gather(-1, actions.long().unsqueeze(-1)).squeeze(-1)

    def entropy(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``, ``(N, n_actions)``
        :return: ``H[f(.|phi)]`` per row, ``(N,)``
        """
        log_probs = F.log_softmax(stats, dim=-1)
        return -(log_probs.exp() * log_probs).sum(dim=-1)

    def entropy_gradient(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``, ``(N, n_actions)``
        :return: ``grad_phi H = -pi (log pi + H)`` per row, ``(N, n_actions)``
        """
        with th.no_grad():
            log_probs = F.log_softmax(stats, dim=-1)
            probs = log_probs.exp()
            entropy = -(probs * log_probs).sum(dim=-1, keepdim=True)
            return -probs * (log_probs + entropy)

    def entropy_log_prob_gradient(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``, ``(N, n_actions)``
        :return: the gradient of ``H = -sum_a pi(a) log pi(a)`` w.r.t. the log-probabilities as independent
            coordinates, ``-pi (log pi + 1)``, ``(N, n_actions)``
        """
        with th.no_grad():
            log_probs = F.log_softmax(stats, dim=-1)
            return -log_probs.exp() * (log_probs + 1.0)

    def logits_gradient(self, stats: th.Tensor, log_prob_grad: th.Tensor) -> th.Tensor:
        """
        Chain rule through ``log_softmax``: a gradient ``G`` w.r.t. the log-probabilities as independent coordinates
        becomes ``G - pi sum(G)`` w.r.t. the logits ``phi``.

        :param stats: ``phi``, ``(N, n_actions)``
        :param log_prob_grad: ``G``, ``(N, n_actions)``
        :return: the gradient w.r.t. ``phi``, ``(N, n_actions)``
        """
        with th.no_grad():
            return log_prob_grad - F.softmax(stats, dim=-1) * log_prob_grad.sum(dim=-1, keepdim=True)

    def kl(self, average_stats: th.Tensor, stats: th.Tensor) -> th.Tensor:
        """
        :param average_stats: ``phi_avg``, ``(N, n_actions)``
        :param stats: ``phi``, ``(N, n_actions)``
        :return: ``KL[f(.|phi_avg) || f(.|phi)]`` per row, ``(N,)``
        """
        log_p_avg, log_p = F.log_softmax(average_stats, dim=-1), F.log_softmax(stats, dim=-1)
        return (log_p_avg.exp() * (log_p_avg - log_p)).sum(dim=-1)

    def behaviour_kl(self, behaviour_stats: th.Tensor, stats: th.Tensor) -> th.Tensor:
        """
        :param behaviour_stats: stored log-probabilities of mu, ``(N, n_actions)``
        :param stats: ``phi``, ``(N, n_actions)``
        :return: ``KL[mu || f(.|phi)]`` per row, ``(N,)``
        """
        return (behaviour_stats.exp() * (behaviour_stats - F.log_softmax(stats, dim=-1))).sum(dim=-1)

    def kl_gradient(self, average_stats: th.Tensor, stats: th.Tensor) -> th.Tensor:
        """
        :param average_stats: ``phi_avg``, ``(N, n_actions)``
        :param stats: ``phi``, ``(N, n_actions)``
        :return: ``k = softmax(phi) - softmax(phi_avg)`` per row, ``(N, n_actions)``
        """
        with th.no_grad():
            return F.softmax(stats, dim=-1) - F.softmax(average_stats, dim=-1)

    def sample(self, stats: th.Tensor, n_samples: int | None = None) -> th.Tensor:
        """
        The draws of ``Categorical(logits=stats).sample(shape)``, without its per-call argument checks.

        :param stats: ``phi``, ``(..., n_actions)``
        :param n_samples: draw ``(n_samples, ...)`` actions instead of ``(...)``
        :return: integer actions
        """
        shape = th.Size([] if n_samples is None else [n_samples])
        with th.no_grad():
            probs = F.softmax(stats, dim=-1).reshape(-1, stats.shape[-1])  # (..., n_actions) -> (N, n_actions)
            samples = th.multinomial(probs, shape.numel(), replacement=True).T  # (n, N)
            return samples.reshape(shape + stats.shape[:-1])

    def mode(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``, ``(N, n_actions)``
        :return: the most probable action of each row, ``(N,)``
        """
        return stats.argmax(dim=-1)


class DiagGaussian:
    """
    Diagonal Gaussian with a state-independent log-std, learned (inside ``phi``) or fixed.

    :param action_dim: ``d``
    :param learn_std: whether the log-std is part of ``phi`` (``(N, 2d)``) or fixed (``phi`` is the mean, ``(N, d)``)
    :param log_std: the policy's log-std parameter ``(d,)``; read at every call, so it may move devices or be loaded
    """

    def __init__(self, action_dim: int, learn_std: bool, log_std: th.Tensor) -> None:
        self.action_dim = action_dim
        self.learn_std = learn_std
        self.log_std = log_std
        self.behaviour_dim = 2 * action_dim

    def statistics(self, action_out: th.Tensor, log_std: th.Tensor | None = None) -> th.Tensor:
        """
        :param action_out: the mean, output of the policy's last layer, ``(N, d)``
        :param log_std: the log-std parameter to use ``(d,)``: the policy's by default (the average network has its own)
        :return: ``phi``: ``(N, 2d)`` with a learned std, ``(N, d)`` with a fixed one
        """
        if not self.learn_std:
            return action_out
        log_std = self.log_std if log_std is None else log_std
        # (d,) -> (N, d), then (N, d) + (N, d) -> (N, 2d)
        return th.cat([action_out, log_std.expand_as(action_out)], dim=-1)

    def mean_log_std(self, stats: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        :param stats: ``phi``
        :return: the mean ``(N, d)`` and the clamped log-std ``(N, d)``
        """
        if self.learn_std:
            mean, log_std = stats.split(self.action_dim, dim=-1)
        else:
            mean, log_std = stats, self.log_std.expand_as(stats)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def behaviour_statistics(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``
        :return: what the replay stores of mu: the mean and the clamped log-std, ``(N, 2d)``
        """
        return th.cat(self.mean_log_std(stats), dim=-1)

    def log_prob(self, stats: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``, ``(..., p)``
        :param actions: actions in ``[-1, 1]`` space (not clipped), ``(..., d)``
        :return: ``log f(a|phi)`` summed over the action dimensions, ``(...)``
        """
        mean, log_std = self.mean_log_std(stats)
        return gaussian_log_prob(actions, mean, log_std)

    def log_prob_gradient(self, stats: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        Closed-form ``grad_phi log f(a|phi)`` of each row (tested against autograd of :meth:`log_prob`):
        ``(a - mean) / std^2`` w.r.t. the mean and ``(a - mean)^2 / std^2 - 1`` w.r.t. each (unclamped) log-std.

        :param stats: ``phi``, ``(N, p)``
        :param actions: actions, ``(N, d)``, or ``k`` actions per state ``(k, N, d)``
        :return: ``(N, p)``, or ``(k, N, p)``
        """
        with th.no_grad():
            mean, log_std = self.mean_log_std(stats)
            scaled = (actions - mean) * th.exp(-log_std)  # (a - mean) / std
            return self._stats_gradient(stats, scaled * th.exp(-log_std), scaled**2 - 1.0)

    def behaviour_log_prob(self, behaviour_stats: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param behaviour_stats: stored mean and log-std of mu, ``(..., 2d)``
        :param actions: actions, ``(..., d)``
        :return: ``log mu(a|x)``, ``(...)``
        """
        mean, log_std = behaviour_stats.split(self.action_dim, dim=-1)
        return gaussian_log_prob(actions, mean, log_std)

    def entropy(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``
        :return: ``H[f(.|phi)]`` per row, ``(N,)``
        """
        _, log_std = self.mean_log_std(stats)
        return (log_std + 0.5 + _LOG_SQRT_2PI).sum(dim=-1)

    def _stats_gradient(self, stats: th.Tensor, mean_grad: th.Tensor, log_std_grad: th.Tensor) -> th.Tensor:
        """
        Gradient w.r.t. ``phi`` of a function of ``mean_log_std(phi)``, from its gradients w.r.t. the mean and the
        clamped log-std (zero where the clamp is active, as autograd has it).
        """
        if not self.learn_std:
            return mean_grad  # phi is the mean only
        log_std = stats[..., self.action_dim :]  # before the clamp
        inside = (log_std >= LOG_STD_MIN) & (log_std <= LOG_STD_MAX)
        return th.cat([mean_grad, log_std_grad * inside], dim=-1)

    def entropy_gradient(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``
        :return: ``grad_phi H``: 0 w.r.t. the mean, 1 w.r.t. each (unclamped) log-std, ``(N, p)``
        """
        with th.no_grad():
            mean, _ = self.mean_log_std(stats)
            return self._stats_gradient(stats, th.zeros_like(mean), th.ones_like(mean))

    def kl(self, average_stats: th.Tensor, stats: th.Tensor) -> th.Tensor:
        """
        :param average_stats: ``phi_avg``
        :param stats: ``phi``
        :return: ``KL[f(.|phi_avg) || f(.|phi)]`` per row, summed over the action dimensions, ``(N,)``
        """
        return _gaussian_kl(*self.mean_log_std(average_stats), *self.mean_log_std(stats))

    def behaviour_kl(self, behaviour_stats: th.Tensor, stats: th.Tensor) -> th.Tensor:
        """
        :param behaviour_stats: stored mean and log-std of mu, ``(N, 2d)``
        :param stats: ``phi``
        :return: ``KL[mu || f(.|phi)]`` per row, summed over the action dimensions, ``(N,)``
        """
        behaviour_mean, behaviour_log_std = behaviour_stats.split(self.action_dim, dim=-1)
        return _gaussian_kl(behaviour_mean, behaviour_log_std, *self.mean_log_std(stats))

    def kl_gradient(self, average_stats: th.Tensor, stats: th.Tensor) -> th.Tensor:
        """
        :param average_stats: ``phi_avg``
        :param stats: ``phi``
        :return: ``k``: ``(mean - mean_avg) / std^2`` w.r.t. the mean, ``1 - (std_avg^2 + (mean_avg - mean)^2) / std^2``
            w.r.t. the log-std, ``(N, p)``
        """
        with th.no_grad():
            mean_avg, log_std_avg = self.mean_log_std(average_stats)
            mean, log_std = self.mean_log_std(stats)
            inv_var = th.exp(-2.0 * log_std)
            mean_grad = (mean - mean_avg) * inv_var
            log_std_grad = 1.0 - (th.exp(2.0 * log_std_avg) + (mean_avg - mean) ** 2) * inv_var
            return self._stats_gradient(stats, mean_grad, log_std_grad)

    def sample(self, stats: th.Tensor, n_samples: int | None = None) -> th.Tensor:
        """
        :param stats: ``phi``, ``(N, p)``
        :param n_samples: draw ``(n_samples, N, d)`` actions instead of ``(N, d)``
        :return: actions in ``[-1, 1]`` space, not clipped, without gradient
        """
        shape = th.Size([] if n_samples is None else [n_samples])
        with th.no_grad():
            mean, log_std = self.mean_log_std(stats)
            return mean + log_std.exp() * th.randn(shape + mean.shape, device=mean.device, dtype=mean.dtype)

    def mode(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``
        :return: the mean, ``(N, d)``
        """
        return self.mean_log_std(stats)[0]


ACERDistribution = CategoricalLogits | DiagGaussian


def make_distribution(action_space: spaces.Space, learn_std: bool, log_std: th.Tensor | None) -> ACERDistribution:
    """
    The distribution family of an action space.

    :param action_space: ``Discrete`` or ``Box``
    :param learn_std: Box: learned or fixed std
    :param log_std: Box: the policy's log-std parameter
    :return: the family
    """
    if isinstance(action_space, spaces.Discrete):
        return CategoricalLogits(int(action_space.n))
    if isinstance(action_space, spaces.Box):
        assert log_std is not None, "a Box policy needs its log-std parameter"
        return DiagGaussian(get_action_dim(action_space), learn_std, log_std)
    raise ValueError(f"ACER supports Discrete and Box action spaces, got {action_space}")

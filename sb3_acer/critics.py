"""
ACER's critic heads, on the critic latent of the shared network (Wang et al., 2017):

* :class:`QCritic` (``spaces.Discrete``, Section 3): ``Q(x, .)`` for every action and ``V(x) = sum_a pi(a|x) Q(x, a)``.
* :class:`StochasticDuelingCritic` (``spaces.Box``, Section 4, Fig. 2): heads ``V(x)`` and ``A(x, a)``, with
  ``Q~(x, a) = V(x) + A(x, a) - (1/n) sum_i A(x, u_i)``, ``u_i ~ pi(.|x)``.

Both give ``values(stats, latent)``; the rest is what the algorithm box of each action space (Algorithm 2 or 3) uses.
"""

import torch as th
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn
from torch.nn import functional as F


class QCritic(nn.Module):
    """
    :param latent_dim: size of the critic latent
    :param n_actions: number of discrete actions
    """

    def __init__(self, latent_dim: int, n_actions: int) -> None:
        super().__init__()
        self.q_net = nn.Linear(latent_dim, n_actions)

    def forward(self, latent_vf: th.Tensor) -> th.Tensor:
        """
        :param latent_vf: critic latent, ``(N, l)``
        :return: ``Q(x, .)``, ``(N, n_actions)``
        """
        return self.q_net(latent_vf)

    def values(self, stats: th.Tensor, latent_vf: th.Tensor) -> th.Tensor:
        """
        :param stats: the logits ``phi``, ``(N, n_actions)``
        :param latent_vf: critic latent, ``(N, l)``
        :return: ``V(x) = sum_a pi(a|x) Q(x, a)``, ``(N,)``
        """
        return (F.softmax(stats, dim=-1) * self.q_net(latent_vf)).sum(dim=-1)


class StochasticDuelingCritic(nn.Module):
    """
    :param latent_dim: size of the critic latent
    :param action_dim: ``d``
    :param net_arch: hidden layers of the ``A(x, a)`` head, on ``(critic latent, action)``
    :param activation_fn: activation of the ``A`` head
    """

    def __init__(self, latent_dim: int, action_dim: int, net_arch: list[int], activation_fn: type[nn.Module]) -> None:
        super().__init__()
        self.value_net = nn.Linear(latent_dim, 1)
        self.advantage_net = nn.Sequential(*create_mlp(latent_dim + action_dim, 1, net_arch, activation_fn))

    def values(self, stats: th.Tensor | None, latent_vf: th.Tensor) -> th.Tensor:
        """
        :param stats: unused (the value head does not depend on pi)
        :param latent_vf: critic latent, ``(N, l)``
        :return: ``V(x)``, ``(N,)``
        """
        return self.value_net(latent_vf).squeeze(-1)

    def forward(self, latent_vf: th.Tensor, actions: th.Tensor, samples: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        ``Q~(x, a) = V(x) + A(x, a) - (1/n) sum_i A(x, u_i)``. Actions are clipped to ``[-1, 1]`` before they reach
        ``A``: the critic sees the action the environment received.

        :param latent_vf: critic latent, ``(N, l)``
        :param actions: ``m`` actions per state, ``(m, N, d)``
        :param samples: the ``n`` samples ``u_i ~ pi(.|x)``, ``(n, N, d)``, without gradient
        :return: ``Q~`` of each action ``(m, N)`` and ``V(x)`` ``(N,)``
        """
        n_actions = actions.shape[0]
        all_actions = th.cat([actions, samples], dim=0).clamp(-1.0, 1.0)  # (m + n, N, d)
        advantages = self.advantages(latent_vf, all_actions)  # (m + n, N)
        values = self.values(None, latent_vf)  # (N,)
        q_tilde = values + advantages[:n_actions] - advantages[n_actions:].mean(dim=0)
        return q_tilde, values

    def advantages(self, latent_vf: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        ``A(x, a)`` of ``k`` actions per state: ``advantage_net`` on ``(latent, action)``, with its first layer split
        as ``W [l; a] + b = (W_l l + b) + W_a a``, so that the latent's part is computed once per state rather than
        once per action (the same function and parameters, at about a ``k``-th of the first layer's cost).

        :param latent_vf: critic latent, ``(N, l)``
        :param actions: ``(k, N, d)``, already clipped
        :return: ``(k, N)``
        """
        first, *rest = self.advantage_net
        assert isinstance(first, nn.Linear)
        latent_dim = latent_vf.shape[-1]
        latent_part = F.linear(latent_vf, first.weight[:, :latent_dim], first.bias)  # (N, h), once per state
        action_part = F.linear(actions, first.weight[:, latent_dim:])  # (k, N, h)
        hidden = latent_part + action_part  # (N, h) + (k, N, h) -> (k, N, h): the first layer's pre-activation
        for layer in rest:
            hidden = layer(hidden)
        return hidden.squeeze(-1)  # (k, N, 1) -> (k, N)

"""
ACER policies: one network with a policy head and a critic head (Wang et al., 2017).

* ``spaces.Discrete`` actions: the policy head gives logits, the critic head ``Q(x, .)`` for every
  action (Section 3), and ``V(x) = sum_a pi(a|x) Q(x, a)``.
* ``spaces.Box`` actions: a diagonal Gaussian in the normalised action space ``[-1, 1]^d`` and a
  stochastic dueling network (Section 4, Fig. 2): heads ``V(x)`` and ``A(x, a)``, with
  ``Q~(x, a) = V(x) + A(x, a) - (1/n) sum_i A(x, u_i)``, ``u_i ~ pi(.|x)``.

The *distribution statistics* ``phi`` on which the trust region acts (eq. 11-12) are:

* discrete: the logits (unnormalised log-probabilities); the KL and the log-probabilities are
  computed with ``log_softmax``, so a near-deterministic policy never divides by a probability;
* Box with a learned state-independent log-std: the mean and the log-std, ``(N, 2d)``;
* Box with a fixed std: the mean only, ``(N, d)``.

The average policy network (``average_policy``, eq. 11) is a copy of every module the policy head
depends on; it lives inside the policy, so ``state_dict()``, save/load and ``.to(device)`` carry it.
"""

import copy
import warnings
from functools import partial
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    MlpExtractor,
    NatureCNN,
    create_mlp,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn
from torch.nn import functional as F

#: Bounds of the Gaussian log-std, as in SB3's SAC: they keep densities and KLs finite.
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
_LOG_SQRT_2PI = 0.5 * float(np.log(2.0 * np.pi))
#: Adam's fused kernel runs on cpu from torch 2.4 on (cuda before)
_FUSED_ADAM_ON_CPU = tuple(int(part) for part in th.__version__.split("+")[0].split(".")[:2]) >= (2, 4)


class AveragePolicy(nn.Module):
    """
    Running average of the policy head's parameters (theta_a in the paper), no gradient.

    It is always in evaluation mode, whatever mode the policy is put in: dropout is off and batch norm uses
    its running statistics, which are averaged like the parameters (floating-point buffers only; integer
    buffers such as ``num_batches_tracked`` are not), so the KL target of the trust region is deterministic.

    :param features_extractor: the online features extractor (copied)
    :param policy_net: the online policy MLP (copied)
    :param action_net: the online output layer (copied)
    :param log_std: the online log-std parameter (copied), or None for discrete actions
    """

    def __init__(
        self,
        features_extractor: BaseFeaturesExtractor,
        policy_net: nn.Module,
        action_net: nn.Module,
        log_std: nn.Parameter | None,
    ) -> None:
        super().__init__()
        self.features_extractor = copy.deepcopy(features_extractor)
        self.policy_net = copy.deepcopy(policy_net)
        self.action_net = copy.deepcopy(action_net)
        self.log_std = None if log_std is None else nn.Parameter(log_std.detach().clone())
        self.requires_grad_(False)
        self.train(False)

    def train(self, mode: bool = True) -> "AveragePolicy":
        """
        Stay in evaluation mode (``nn.Module.train`` of the policy reaches this module too).

        :param mode: ignored
        :return: this module
        """
        return super().train(False)


class ACERPolicy(BasePolicy):
    """
    Policy and critic for ACER, for ``spaces.Discrete`` and ``spaces.Box`` actions.

    :param observation_space: Observation space
    :param action_space: Action space (``Discrete`` or ``Box``)
    :param lr_schedule: Learning rate schedule
    :param net_arch: Policy (``pi``) and critic (``vf``) MLPs after the shared features extractor,
        ``dict(pi=[64, 64], vf=[64, 64])`` by default (``[]`` with ``NatureCNN``); a list means both
    :param activation_fn: Activation function
    :param ortho_init: Orthogonal initialisation as in SB3's A2C/PPO
    :param log_std_init: Initial log-std of the Gaussian (Box actions)
    :param learn_std: Learn a state-independent log-std (True) or keep ``exp(log_std_init)`` fixed
        (the paper used a fixed std of 0.3) (Box actions)
    :param advantage_net_arch: Hidden layers of the ``A(x, a)`` head, on ``(critic latent, action)``
        (Box actions)
    :param features_extractor_class: Features extractor, shared by the policy and critic heads
    :param features_extractor_kwargs: Keyword arguments of the features extractor
    :param normalize_images: Divide images by 255
    :param optimizer_class: Optimizer (``th.optim.Adam`` by default)
    :param optimizer_kwargs: Optimizer keyword arguments, excluding the learning rate
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        ortho_init: bool = True,
        log_std_init: float = 0.0,
        learn_std: bool = True,
        advantage_net_arch: list[int] | None = None,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if not isinstance(action_space, (spaces.Discrete, spaces.Box)):
            raise ValueError(f"ACER supports Discrete and Box action spaces, got {action_space}")
        if isinstance(action_space, spaces.Box) and not (
            np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))
        ):
            raise ValueError(f"ACER needs finite Box action bounds to rescale actions to [-1, 1], got {action_space}")
        if optimizer_kwargs is None:
            optimizer_kwargs = {"eps": 1e-5} if optimizer_class == th.optim.Adam else {}
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            # Box actions live in [-1, 1]: ``predict`` rescales them to the bounds
            squash_output=isinstance(action_space, spaces.Box),
            normalize_images=normalize_images,
        )
        if isinstance(net_arch, list) and len(net_arch) > 0 and isinstance(net_arch[0], dict):
            # SB3 < 1.8's list-of-dict form, accepted like SB3's A2C/PPO do
            warnings.warn(
                f"net_arch={net_arch!r}: pass a dict (net_arch=dict(pi=..., vf=...)) instead of a list holding one; "
                f"using net_arch[0]",
                DeprecationWarning,
            )
            net_arch = net_arch[0]
        if net_arch is None:
            net_arch = [] if features_extractor_class == NatureCNN else dict(pi=[64, 64], vf=[64, 64])
        _check_net_arch(net_arch)
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.ortho_init = ortho_init
        self.log_std_init = log_std_init
        self.learn_std = learn_std
        self.advantage_net_arch = [64] if advantage_net_arch is None else advantage_net_arch
        self.is_discrete = isinstance(action_space, spaces.Discrete)
        self.action_dim = int(action_space.n) if isinstance(action_space, spaces.Discrete) else get_action_dim(action_space)
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.features_extractor = self.make_features_extractor()
        self.mlp_extractor = MlpExtractor(
            self.features_extractor.features_dim, net_arch=self.net_arch, activation_fn=self.activation_fn
        )
        latent_pi, latent_vf = self.mlp_extractor.latent_dim_pi, self.mlp_extractor.latent_dim_vf
        self.action_net = nn.Linear(latent_pi, self.action_dim)  # logits, or the Gaussian mean
        self.log_std: nn.Parameter | None = None
        critic_heads: list[nn.Module]
        if self.is_discrete:
            self.q_net = nn.Linear(latent_vf, self.action_dim)
            critic_heads = [self.q_net]
        else:
            self.log_std = nn.Parameter(th.full((self.action_dim,), float(self.log_std_init)), requires_grad=self.learn_std)
            self.value_net = nn.Linear(latent_vf, 1)
            self.advantage_net = nn.Sequential(
                *create_mlp(latent_vf + self.action_dim, 1, self.advantage_net_arch, self.activation_fn)
            )
            critic_heads = [self.value_net, self.advantage_net]
        if self.ortho_init:
            gains = {self.features_extractor: np.sqrt(2), self.mlp_extractor: np.sqrt(2), self.action_net: 0.01}
            gains.update({head: 1.0 for head in critic_heads})
            for module, gain in gains.items():
                module.apply(partial(self.init_weights, gain=gain))
        self.average_policy = AveragePolicy(
            self.features_extractor, self.mlp_extractor.policy_net, self.action_net, self.log_std
        )
        # built once: ``load_state_dict`` updates these tensors in place, ``_apply`` (``.to(device)``) rebuilds the list
        self._average_pairs = self._policy_head_parameters()
        trainable = [param for param in self.parameters() if param.requires_grad]
        self.optimizer = self.optimizer_class(trainable, lr=lr_schedule(1), **self._optimizer_options())  # type: ignore[call-arg]

    def _optimizer_options(self) -> dict[str, Any]:
        """
        ``optimizer_kwargs``, plus Adam's fused implementation (one kernel for all parameters, on cpu too) unless
        ``optimizer_kwargs`` chooses an implementation: the same update with far less per-step overhead.
        """
        implementation_keys = {"fused", "foreach", "capturable", "differentiable"}
        if (
            self.optimizer_class is th.optim.Adam
            and _FUSED_ADAM_ON_CPU
            and not implementation_keys & self.optimizer_kwargs.keys()
        ):
            return {"fused": True, **self.optimizer_kwargs}
        return self.optimizer_kwargs

    def _apply(self, fn: Any, *args: Any, **kwargs: Any) -> "ACERPolicy":
        # ``.to(device)`` keeps the parameters but replaces the buffers: rebuild the averaged pairs
        result = super()._apply(fn, *args, **kwargs)
        self._average_pairs = self._policy_head_parameters()
        return result

    @property
    def device(self) -> th.device:
        """The device of the parameters: that of the output layer (``BaseModel`` walks ``parameters()`` on every call)."""
        return self.action_net.weight.device

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                ortho_init=self.ortho_init,
                log_std_init=self.log_std_init,
                learn_std=self.learn_std,
                advantage_net_arch=self.advantage_net_arch,
                lr_schedule=self._dummy_schedule,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
            )
        )
        return data

    # ------------------------------------------------------------------ statistics phi

    def _statistics(self, action_out: th.Tensor, log_std: th.Tensor | None) -> th.Tensor:
        """Distribution statistics ``phi`` from the output layer (see the module docstring)."""
        if self.is_discrete or not self.learn_std:
            return action_out
        assert log_std is not None
        # (d,) -> (N, d), then (N, d) + (N, d) -> (N, 2d)
        return th.cat([action_out, log_std.expand_as(action_out)], dim=-1)

    def mean_log_std(self, stats: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        Gaussian mean and (clamped) log-std from the statistics ``phi``.

        :param stats: ``phi``, ``(N, 2d)`` or ``(N, d)`` with a fixed std
        :return: mean ``(N, d)`` and log-std ``(N, d)``
        """
        if self.learn_std:
            mean, log_std = stats.split(self.action_dim, dim=-1)
        else:
            assert self.log_std is not None
            mean, log_std = stats, self.log_std.expand_as(stats)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def statistics(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """
        One pass through the shared network.

        :param obs: observations, ``N`` rows
        :return: the statistics ``phi`` ``(N, p)`` and the critic latent ``(N, latent_dim_vf)``
        """
        features = self.extract_features(obs, self.features_extractor)
        latent_pi, latent_vf = self.mlp_extractor(features)
        return self._statistics(self.action_net(latent_pi), self.log_std), latent_vf

    def average_statistics(self, obs: PyTorchObs) -> th.Tensor:
        """
        Statistics ``phi_avg`` of the average policy network, without gradient.

        :param obs: observations, ``N`` rows
        :return: ``phi_avg``, ``(N, p)``
        """
        average = self.average_policy
        with th.no_grad():
            features = self.extract_features(obs, average.features_extractor)
            return self._statistics(average.action_net(average.policy_net(features)), average.log_std)

    def log_prob(self, stats: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        Log-density of Box actions under the Gaussian ``phi``, summed over action dimensions.

        :param stats: ``phi``, ``(..., p)``
        :param actions: actions in ``[-1, 1]`` space (not clipped), ``(..., d)``
        :return: ``log pi(a|x)``, ``(...)``
        """
        mean, log_std = self.mean_log_std(stats)
        return gaussian_log_prob(actions, mean, log_std)

    def behaviour_statistics(self, stats: th.Tensor) -> th.Tensor:
        """
        What the replay buffer stores of mu: log-probabilities of every action (discrete), or the
        Gaussian mean and log-std (Box).

        :param stats: ``phi``, ``(N, p)``
        :return: ``(N, n_actions)`` or ``(N, 2d)``
        """
        if self.is_discrete:
            return F.log_softmax(stats, dim=-1)
        return th.cat(self.mean_log_std(stats), dim=-1)

    def behaviour_log_prob(self, behaviour_stats: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        ``log mu(a|x)`` of Box actions from stored behaviour statistics.

        :param behaviour_stats: stored mean and log-std, ``(..., 2d)``
        :param actions: actions, ``(..., d)``
        :return: ``(...)``
        """
        mean, log_std = behaviour_stats.split(self.action_dim, dim=-1)
        return gaussian_log_prob(actions, mean, log_std)

    def entropy(self, stats: th.Tensor) -> th.Tensor:
        """
        :param stats: ``phi``, ``(N, p)``
        :return: entropy of ``f(.|phi)`` per row, ``(N,)``
        """
        if self.is_discrete:
            log_probs = F.log_softmax(stats, dim=-1)
            return -(log_probs.exp() * log_probs).sum(dim=-1)
        _, log_std = self.mean_log_std(stats)
        return (log_std + 0.5 + _LOG_SQRT_2PI).sum(dim=-1)

    def kl_from_average(self, average_stats: th.Tensor, stats: th.Tensor) -> th.Tensor:
        """
        ``KL[f(.|phi_avg) || f(.|phi)]`` per row, summed over Box action dimensions (eq. 11).

        :param average_stats: ``phi_avg``, ``(N, p)``
        :param stats: ``phi``, ``(N, p)``
        :return: ``(N,)``
        """
        if self.is_discrete:
            log_p_avg, log_p = F.log_softmax(average_stats, dim=-1), F.log_softmax(stats, dim=-1)
            return (log_p_avg.exp() * (log_p_avg - log_p)).sum(dim=-1)
        mean_avg, log_std_avg = self.mean_log_std(average_stats)
        mean, log_std = self.mean_log_std(stats)
        var_ratio = th.exp(2.0 * (log_std_avg - log_std))
        mean_term = ((mean_avg - mean) * th.exp(-log_std)) ** 2
        return (log_std - log_std_avg + 0.5 * (var_ratio + mean_term - 1.0)).sum(dim=-1)

    def _stats_gradient(self, stats: th.Tensor, mean_grad: th.Tensor, log_std_grad: th.Tensor) -> th.Tensor:
        """
        Gradient w.r.t. ``phi`` of a Box function of ``mean_log_std(phi)``, from its gradients w.r.t. the
        mean and the clamped log-std (zero where the clamp is active, as autograd has it).

        :param stats: ``phi``, ``(N, p)``
        :param mean_grad: ``(N, d)``
        :param log_std_grad: ``(N, d)``
        :return: ``(N, p)``
        """
        if not self.learn_std:
            return mean_grad  # phi is the mean only
        log_std = stats[..., self.action_dim :]  # before the clamp
        inside = (log_std >= LOG_STD_MIN) & (log_std <= LOG_STD_MAX)
        return th.cat([mean_grad, log_std_grad * inside], dim=-1)

    def entropy_gradient(self, stats: th.Tensor) -> th.Tensor:
        """
        Closed-form gradient of each row's ``entropy(phi)`` w.r.t. ``phi`` (tested against autograd):
        ``-pi (log pi + H)`` for logits, and 1 w.r.t. each (unclamped) Gaussian log-std.

        :param stats: ``phi``, ``(N, p)``
        :return: ``(N, p)``
        """
        with th.no_grad():
            if self.is_discrete:
                log_probs = F.log_softmax(stats, dim=-1)
                probs = log_probs.exp()
                entropy = -(probs * log_probs).sum(dim=-1, keepdim=True)
                return -probs * (log_probs + entropy)
            mean, _ = self.mean_log_std(stats)
            return self._stats_gradient(stats, th.zeros_like(mean), th.ones_like(mean))

    def kl_gradient(self, average_stats: th.Tensor, stats: th.Tensor) -> th.Tensor:
        """
        Closed-form ``k = d KL[f(.|phi_avg) || f(.|phi)] / d phi`` of each row (eq. 11, tested against
        autograd of ``kl_from_average``): ``softmax(phi) - softmax(phi_avg)`` for logits, and for a Gaussian
        ``(mean - mean_avg) / std^2`` w.r.t. the mean, ``1 - (std_avg^2 + (mean_avg - mean)^2) / std^2``
        w.r.t. the log-std.

        :param average_stats: ``phi_avg``, ``(N, p)``
        :param stats: ``phi``, ``(N, p)``
        :return: ``(N, p)``
        """
        with th.no_grad():
            if self.is_discrete:
                return F.softmax(stats, dim=-1) - F.softmax(average_stats, dim=-1)
            mean_avg, log_std_avg = self.mean_log_std(average_stats)
            mean, log_std = self.mean_log_std(stats)
            inv_var = th.exp(-2.0 * log_std)
            mean_grad = (mean - mean_avg) * inv_var
            log_std_grad = 1.0 - (th.exp(2.0 * log_std_avg) + (mean_avg - mean) ** 2) * inv_var
            return self._stats_gradient(stats, mean_grad, log_std_grad)

    def sample(self, stats: th.Tensor, n_samples: int | None = None) -> th.Tensor:
        """
        Sample actions from ``f(.|phi)`` without gradient.

        :param stats: ``phi``, ``(N, p)``
        :param n_samples: draw ``(n_samples, N, ...)`` actions instead of ``(N, ...)``
        :return: integer actions ``(N,)`` or Box actions in ``[-1, 1]`` space (not clipped) ``(N, d)``
        """
        shape = th.Size([] if n_samples is None else [n_samples])
        with th.no_grad():
            if self.is_discrete:
                # the draws of Categorical(logits=stats).sample(shape), without its per-call argument checks
                probs = F.softmax(stats, dim=-1).reshape(-1, stats.shape[-1])  # (..., n_actions) -> (N, n_actions)
                samples = th.multinomial(probs, shape.numel(), replacement=True).T  # (n, N)
                return samples.reshape(shape + stats.shape[:-1])
            mean, log_std = self.mean_log_std(stats)
            return mean + log_std.exp() * th.randn(shape + mean.shape, device=mean.device, dtype=mean.dtype)

    # ------------------------------------------------------------------ critic

    def q_values(self, latent_vf: th.Tensor) -> th.Tensor:
        """
        :param latent_vf: critic latent, ``(N, l)``
        :return: ``Q(x, .)`` for every discrete action, ``(N, n_actions)``
        """
        return self.q_net(latent_vf)

    def state_values(self, stats: th.Tensor, latent_vf: th.Tensor) -> th.Tensor:
        """
        ``V(x)``: ``sum_a pi(a|x) Q(x, a)`` (discrete) or the value head (Box).

        :param stats: ``phi``, ``(N, p)``
        :param latent_vf: critic latent, ``(N, l)``
        :return: ``(N,)``
        """
        if self.is_discrete:
            return (F.softmax(stats, dim=-1) * self.q_values(latent_vf)).sum(dim=-1)
        return self.value_net(latent_vf).squeeze(-1)

    def dueling_q_values(
        self, stats: th.Tensor, latent_vf: th.Tensor, actions: th.Tensor, n_samples: int
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        Stochastic dueling network (Fig. 2): ``Q~(x, a) = V(x) + A(x, a) - (1/n) sum_i A(x, u_i)``,
        ``u_i ~ pi(.|x)`` sampled without gradient. Actions are clipped to ``[-1, 1]`` before they
        reach ``A``: the critic sees the action the environment received.

        :param stats: ``phi``, ``(N, p)``
        :param latent_vf: critic latent, ``(N, l)``
        :param actions: ``m`` actions per state, ``(m, N, d)``
        :param n_samples: ``n`` >= 1
        :return: ``Q~`` for each action ``(m, N)`` and ``V(x)`` ``(N,)``
        """
        n_actions = actions.shape[0]
        samples = self.sample(stats.detach(), n_samples)  # (n, N, d)
        # (m + n, N, d) and (N, l) -> (m + n, N, l + d)
        all_actions = th.cat([actions, samples], dim=0).clamp(-1.0, 1.0)
        inputs = th.cat([latent_vf.expand(all_actions.shape[0], *latent_vf.shape), all_actions], dim=-1)
        advantages = self.advantage_net(inputs).squeeze(-1)  # (m + n, N)
        values = self.value_net(latent_vf).squeeze(-1)  # (N,)
        q_tilde = values + advantages[:n_actions] - advantages[n_actions:].mean(dim=0)
        return q_tilde, values

    # ------------------------------------------------------------------ acting

    def act(self, obs: PyTorchObs, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor]:
        """
        Act once per step: sample from pi and return the behaviour statistics of that pi.

        :param obs: observations
        :param deterministic: take the mode instead of sampling
        :return: actions (Box: in ``[-1, 1]`` space, not clipped) and behaviour statistics
        """
        features = self.extract_features(obs, self.features_extractor)
        stats = self._statistics(self.action_net(self.mlp_extractor.forward_actor(features)), self.log_std)
        if deterministic:
            actions = stats.argmax(dim=-1) if self.is_discrete else self.mean_log_std(stats)[0]
        else:
            actions = self.sample(stats)
        return actions, self.behaviour_statistics(stats)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        actions, _ = self.act(observation, deterministic)
        return actions if self.is_discrete else actions.clamp(-1.0, 1.0)

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    # ------------------------------------------------------------------ average network

    def update_average(self, decay: float) -> None:
        """
        Polyak averaging ``theta_a <- decay * theta_a + (1 - decay) * theta`` (Section 3.3).

        :param decay: ``alpha`` in [0, 1]
        """
        average, online = self._average_pairs
        with th.no_grad():
            th._foreach_lerp_(average, online, 1.0 - decay)

    def _policy_head_parameters(self) -> tuple[list[th.Tensor], list[th.Tensor]]:
        """
        The average network's parameters and floating-point buffers (batch-norm statistics) and, in the same
        order, the online ones they average.
        """

        def tensors(modules: list[nn.Module], log_std: th.Tensor | None) -> list[th.Tensor]:
            params = [param for module in modules for param in module.parameters()]
            buffers = [buffer for module in modules for buffer in module.buffers() if buffer.is_floating_point()]
            return [*params, *([] if log_std is None else [log_std]), *buffers]

        avg = self.average_policy
        online = tensors([self.features_extractor, self.mlp_extractor.policy_net, self.action_net], self.log_std)
        # same order as ``online`` (``parameters()`` would list avg.log_std, a direct parameter, first)
        average = tensors([avg.features_extractor, avg.policy_net, avg.action_net], avg.log_std)
        return average, online


def _check_net_arch(net_arch: Any) -> None:
    """Raise ``ValueError`` unless ``net_arch`` is a list of layer sizes or ``dict(pi=[...], vf=[...])``."""

    def is_sizes(value: Any) -> bool:
        return isinstance(value, (list, tuple)) and all(
            isinstance(size, (int, np.integer)) and not isinstance(size, bool) and size > 0 for size in value
        )

    if isinstance(net_arch, dict):
        ok = set(net_arch) <= {"pi", "vf"} and all(is_sizes(value) for value in net_arch.values())
    else:
        ok = is_sizes(net_arch)
    if not ok:
        raise ValueError(
            f"net_arch must be a list of layer sizes (shared by pi and vf), e.g. [64, 64], or dict(pi=[64, 64], vf=[64, 64]), "
            f"got {net_arch!r}"
        )


def gaussian_log_prob(actions: th.Tensor, mean: th.Tensor, log_std: th.Tensor) -> th.Tensor:
    """
    Diagonal Gaussian log-density, summed over the last dimension.

    :param actions: ``(..., d)``
    :param mean: ``(..., d)``
    :param log_std: ``(..., d)``
    :return: ``(...)``
    """
    return (-0.5 * ((actions - mean) * th.exp(-log_std)) ** 2 - log_std - _LOG_SQRT_2PI).sum(dim=-1)


class ACERCnnPolicy(ACERPolicy):
    """ACER policy with SB3's NatureCNN features extractor (images)."""

    def __init__(
        self, observation_space: spaces.Space, action_space: spaces.Space, lr_schedule: Schedule, **kwargs: Any
    ) -> None:
        kwargs.setdefault("features_extractor_class", NatureCNN)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)


class ACERMultiInputPolicy(ACERPolicy):
    """ACER policy with SB3's CombinedExtractor (``spaces.Dict`` observations)."""

    def __init__(
        self, observation_space: spaces.Space, action_space: spaces.Space, lr_schedule: Schedule, **kwargs: Any
    ) -> None:
        kwargs.setdefault("features_extractor_class", CombinedExtractor)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)


MlpPolicy = ACERPolicy
CnnPolicy = ACERCnnPolicy
MultiInputPolicy = ACERMultiInputPolicy

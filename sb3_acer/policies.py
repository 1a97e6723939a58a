"""
ACER policies: one network with a policy head and a critic head (Wang et al., 2017).

The policy holds the networks: a features extractor shared by both heads, SB3's ``MlpExtractor``, the output layer
of the distribution statistics ``phi`` (``action_net``, plus a state-independent ``log_std`` for Box actions), the
critic (:mod:`sb3_acer.critics`: ``Q`` for ``Discrete`` actions, the stochastic dueling network for ``Box``) and the
average policy network. The maths of the action distribution on ``phi`` (densities, entropy, KL and their closed-form
gradients, samples) is the :mod:`sb3_acer.distributions` family chosen once from the action space (``distribution``).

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
from stable_baselines3.common.preprocessing import get_action_dim, preprocess_obs
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    MlpExtractor,
    NatureCNN,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_acer.buffers import TrajectorySamples
from sb3_acer.critics import QCritic, StochasticDuelingCritic
from sb3_acer.distributions import ACERDistribution, make_distribution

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
    :param lstm: the online LSTM of a recurrent policy (copied), or None
    """

    def __init__(
        self,
        features_extractor: BaseFeaturesExtractor,
        policy_net: nn.Module,
        action_net: nn.Module,
        log_std: nn.Parameter | None,
        lstm: nn.LSTM | None = None,
    ) -> None:
        super().__init__()
        self.features_extractor = copy.deepcopy(features_extractor)
        self.lstm = None if lstm is None else copy.deepcopy(lstm)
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
    :param share_features_extractor: One features extractor for the policy and the critic (True), or a second one
        for the critic (``vf_features_extractor``), so that the critic's gradient does not move the policy's features
        (not for LSTM policies)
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
        share_features_extractor: bool = True,
    ) -> None:
        if not isinstance(share_features_extractor, bool):
            raise ValueError(f"share_features_extractor must be a bool, got {share_features_extractor!r}")
        self.share_features_extractor = share_features_extractor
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

    def _build_recurrence(self, features_dim: int) -> int:
        """
        Build the layers between the features extractor and the MLPs: none here (recurrent policies add an LSTM).

        :param features_dim: size of the features
        :return: size of the MLPs' input
        """
        return features_dim

    def _build(self, lr_schedule: Schedule) -> None:
        self.features_extractor = self.make_features_extractor()
        #: the critic's own features extractor (``share_features_extractor=False``), else None: the critic reads
        #: ``features_extractor``
        self.vf_features_extractor: BaseFeaturesExtractor | None = (
            None if self.share_features_extractor else self.make_features_extractor()
        )
        #: the LSTM between the features extractor and the MLPs of a recurrent policy (:mod:`sb3_acer.recurrent`)
        self.lstm: nn.LSTM | None = None
        latent_dim = self._build_recurrence(self.features_extractor.features_dim)
        self.mlp_extractor = MlpExtractor(latent_dim, net_arch=self.net_arch, activation_fn=self.activation_fn)
        latent_pi, latent_vf = self.mlp_extractor.latent_dim_pi, self.mlp_extractor.latent_dim_vf
        self.action_net = nn.Linear(latent_pi, self.action_dim)  # logits, or the Gaussian mean
        self.log_std: nn.Parameter | None = None
        self.critic: QCritic | StochasticDuelingCritic
        if self.is_discrete:
            self.critic = QCritic(latent_vf, self.action_dim)
        else:
            self.log_std = nn.Parameter(th.full((self.action_dim,), float(self.log_std_init)), requires_grad=self.learn_std)
            self.critic = StochasticDuelingCritic(latent_vf, self.action_dim, self.advantage_net_arch, self.activation_fn)
        #: the maths of the action distribution on the statistics phi
        self.distribution: ACERDistribution = make_distribution(self.action_space, self.learn_std, self.log_std)
        if self.ortho_init:
            gains = {self.features_extractor: np.sqrt(2), self.mlp_extractor: np.sqrt(2), self.action_net: 0.01}
            if self.vf_features_extractor is not None:
                gains[self.vf_features_extractor] = np.sqrt(2)
            gains.update({head: 1.0 for head in self.critic.children()})
            for module, gain in gains.items():
                module.apply(partial(self.init_weights, gain=gain))
        #: NatureCNN runs in channels-last memory order (weights here, images in :meth:`_preprocess`): the same
        #: convolutions, whose forward and backward are about 1.3x faster on CPU (docs/benchmarks/atari100k.md)
        self.channels_last = isinstance(self.features_extractor, NatureCNN)
        if self.channels_last:
            # after the init, which views the weights as 2-D (torch's stubs of ``Module.to`` omit ``memory_format``)
            for extractor in (self.features_extractor, self.vf_features_extractor):
                if extractor is not None:
                    extractor.to(memory_format=th.channels_last)  # type: ignore[call-overload]
        self.average_policy = AveragePolicy(
            self.features_extractor, self.mlp_extractor.policy_net, self.action_net, self.log_std, self.lstm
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
                share_features_extractor=self.share_features_extractor,
            )
        )
        return data

    # ------------------------------------------------------------------ statistics phi

    def statistics(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """
        One pass through the shared network.

        :param obs: observations, ``N`` rows
        :return: the statistics ``phi`` ``(N, p)`` and the critic latent ``(N, latent_dim_vf)``
        """
        return self._statistics(self._preprocess(obs))

    def average_statistics(self, obs: PyTorchObs) -> th.Tensor:
        """
        Statistics ``phi_avg`` of the average policy network, without gradient.

        :param obs: observations, ``N`` rows
        :return: ``phi_avg``, ``(N, p)``
        """
        return self._average_statistics(self._preprocess(obs))

    def _preprocess(self, obs: PyTorchObs) -> PyTorchObs:
        """
        What ``extract_features`` does before the features extractor: images from uint8 to float in [0, 1], and for
        NatureCNN in channels-last memory order (the values and the shape ``(N, C, H, W)`` are unchanged).
        """
        if self.channels_last and isinstance(obs, th.Tensor) and obs.dim() == 4:
            obs = obs.contiguous(memory_format=th.channels_last)  # before the float conversion: 4x fewer bytes to move
        return preprocess_obs(obs, self.observation_space, normalize_images=self.normalize_images)

    def extract_features(self, obs: PyTorchObs, features_extractor: BaseFeaturesExtractor) -> th.Tensor:
        """
        :meth:`_preprocess`, then the features extractor.

        :param obs: observations
        :param features_extractor: the online or the average network's features extractor
        :return: the features
        """
        return features_extractor(self._preprocess(obs))

    def _statistics(self, preprocessed: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """:meth:`statistics` of observations already through :meth:`_preprocess`."""
        features = self.features_extractor(preprocessed)
        if self.vf_features_extractor is None:
            latent_pi, latent_vf = self.mlp_extractor(features)
        else:  # the critic on its own features: its gradient stops at vf_features_extractor
            latent_pi = self.mlp_extractor.forward_actor(features)
            latent_vf = self.mlp_extractor.forward_critic(self.vf_features_extractor(preprocessed))
        return self.distribution.statistics(self.action_net(latent_pi)), latent_vf

    def _average_statistics(self, preprocessed: PyTorchObs) -> th.Tensor:
        """:meth:`average_statistics` of observations already through :meth:`_preprocess`."""
        average = self.average_policy
        with th.no_grad():
            features = average.features_extractor(preprocessed)
            return self.distribution.statistics(average.action_net(average.policy_net(features)), average.log_std)

    def batch_statistics(self, batch: TrajectorySamples) -> tuple[th.Tensor, th.Tensor]:
        """
        :meth:`statistics` of every row of a batch (segment steps, bootstrap and terminal observations).

        :param batch: the batch
        :return: ``phi`` ``(T * B + B + K, p)`` and the critic latent
        """
        return self.statistics(batch.observations)

    def batch_average_statistics(self, batch: TrajectorySamples) -> th.Tensor:
        """
        :meth:`average_statistics` of the segment steps of a batch.

        :param batch: the batch
        :return: ``phi_avg``, ``(T * B, p)``
        """
        return self.average_statistics(batch.segment_observations)

    def batch_statistics_and_average(self, batch: TrajectorySamples) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """
        :meth:`batch_statistics` and :meth:`batch_average_statistics` in one call, which preprocesses the observations
        once for both networks (for images the uint8-to-float conversion of the batch, otherwise done twice).

        :param batch: the batch
        :return: ``phi`` ``(T * B + B + K, p)``, the critic latent and ``phi_avg`` ``(T * B, p)``
        """
        preprocessed = self._preprocess(batch.observations)
        stats_all, latent_all = self._statistics(preprocessed)
        segment = batch._replace(observations=preprocessed).segment_observations  # the first T * B rows
        return stats_all, latent_all, self._average_statistics(segment)

    # ------------------------------------------------------------------ acting

    def act(self, obs: PyTorchObs, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor]:
        """
        Act once per step: sample from pi and return the behaviour statistics of that pi.

        :param obs: observations
        :param deterministic: take the mode instead of sampling
        :return: actions (Box: in ``[-1, 1]`` space, not clipped) and behaviour statistics
        """
        features = self.extract_features(obs, self.features_extractor)
        stats = self.distribution.statistics(self.action_net(self.mlp_extractor.forward_actor(features)))
        actions = self.distribution.mode(stats) if deterministic else self.distribution.sample(stats)
        return actions, self.distribution.behaviour_statistics(stats)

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
        online_modules = [self.features_extractor, self.mlp_extractor.policy_net, self.action_net]
        average_modules = [avg.features_extractor, avg.policy_net, avg.action_net]
        if self.lstm is not None and avg.lstm is not None:
            online_modules.append(self.lstm)
            average_modules.append(avg.lstm)
        online = tensors(online_modules, self.log_std)
        # same order as ``online`` (``parameters()`` would list avg.log_std, a direct parameter, first)
        average = tensors(average_modules, avg.log_std)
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

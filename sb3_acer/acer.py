"""ACER: Sample Efficient Actor-Critic with Experience Replay (Wang et al., 2017, arXiv:1611.01224)."""

import inspect
import io
import json
import pathlib
import pickle
import warnings
import zipfile
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_pkl
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    RolloutReturn,
    Schedule,
    TrainFreq,
    TrainFrequencyUnit,
)
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv

from sb3_acer.augmentation import shift_batch, shifted_images
from sb3_acer.buffers import (
    TensorObs,
    TrajectoryReplayBuffer,
    TrajectorySamples,
    check_replay_buffer,
    select_replay_buffer,
)
from sb3_acer.distributions import CategoricalLogits
from sb3_acer.policies import ACERPolicy, CnnPolicy, MlpPolicy, MultiInputPolicy
from sb3_acer.recurrent import ACERLstmPolicy, CnnLstmPolicy, MlpLstmPolicy, MultiInputLstmPolicy
from sb3_acer.terms import UpdateTerms, continuous_terms, discrete_terms
from sb3_acer.trust_region import probability_trust_region, trust_region_projection
from sb3_acer.utils import check_arguments, clip_grad_norm_, explained_variance

SelfACER = TypeVar("SelfACER", bound="ACER")

#: Diagnostics of one update, logged under ``train/`` (means over the updates of a ``train()`` call)
DIAGNOSTICS = (
    "policy_loss",
    "bias_correction",
    "q_loss",
    "entropy",
    "truncated_weight",
    "ratio_above_c",
    "kl_to_average",
    "trust_region_adjustment",
    "trust_region_active",
    "explained_variance",
    "grad_norm",
    "q_ret",
)


class ACER(OffPolicyAlgorithm):
    """
    Actor-Critic with Experience Replay (ACER), for ``Discrete`` and ``Box`` action spaces.

    Paper: https://arxiv.org/abs/1611.01224

    Every ``n_steps`` steps of the ``n_envs`` envs, ``train()`` does one update on the segment just
    collected, then ``Poisson(replay_ratio)`` updates on ``batch_size`` segments sampled from the
    trajectory replay. Each update uses Retrace targets, truncated importance sampling with bias
    correction, the trust-region projection against an average policy network, and the critic loss.

    Example (tiny settings; see ``hyperparams/acer.yml`` for tuned ones)::

        >>> from sb3_acer import ACER
        >>> model = ACER("MlpPolicy", "CartPole-v1", n_steps=5, replay_start=50, policy_kwargs=dict(net_arch=[16]), seed=0)
        >>> model = model.learn(total_timesteps=200)
        >>> model.num_timesteps, model.train_freq.frequency
        (200, 5)
        >>> obs = model.get_env().reset()
        >>> action, _ = model.predict(obs, deterministic=True)
        >>> action.shape
        (1,)

    :param policy: The policy model (``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy``, and their LSTM versions
        ``MlpLstmPolicy``, ``CnnLstmPolicy``, ``MultiInputLstmPolicy``)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: Learning rate, constant or a schedule of the remaining progress
    :param n_steps: Trajectory length ``k`` of every update (on-policy and replayed), in steps of one env
    :param buffer_size: Replay capacity in transitions, over all envs
    :param batch_size: Number of segments of ``n_steps`` steps in a replayed update
    :param replay_ratio: Mean of the Poisson number of replayed updates per on-policy update; 0 is on-policy ACER
    :param replay_start: Environment steps collected (counted like ``num_timesteps``) before replayed updates begin
    :param gamma: Discount factor
    :param ent_coef: Entropy coefficient (inside the projected gradient in trust-region mode)
    :param q_coef: Coefficient of the critic loss
    :param max_grad_norm: Maximum norm of the gradient (clipping)
    :param truncation_clip: Importance-weight truncation constant ``c`` (eq. 9)
    :param trust_region: Project the policy gradient onto the trust region of the average policy (eq. 12)
    :param trust_region_delta: Trust-region radius ``delta`` (eq. 11)
    :param trust_region_space: What the trust region acts on: ``"statistics"``, the distribution's statistics phi
        (Categorical: the logits; Gaussian: the mean and log-std), or ``"probabilities"``, a Categorical's probability
        vector (the paper's discrete example and OpenAI Baselines'). The same ``delta`` binds far more often on
        probabilities
    :param average_decay: Decay ``alpha`` of the average policy network, ``theta_a <- alpha theta_a + (1 - alpha) theta``
    :param target_kl: Limit on how far one ``train()`` call moves the policy, as in SB3's PPO: after each update the
        call measures ``KL[mu || pi]``, the mean over the states of the segment just collected (whose mu is the policy
        the call started with), and skips its remaining replayed updates once it exceeds ``1.5 * target_kl``. The
        trust region bounds each state's own step, not this; None (default) sets no limit
    :param n_sdn_samples: Number of samples ``n`` of the stochastic dueling network (Box actions)
    :param n_correction_samples: Number of actions ``a' ~ pi(.|x)`` drawn per state for the bias-correction term of
        the policy gradient (eq. 16; Box actions), which then takes their mean; the paper draws 1. Discrete actions
        take the exact sum over actions instead
    :param lstm_burn_in: LSTM policies: steps before each replayed segment unrolled without gradient from the stored
        state, to refresh it (R2D2's burn-in); 0 starts from the stored state itself
    :param random_shift: DrQ's augmentation of image observations in replayed segments: each image shifted by up to
        this many pixels on each axis, its border repeated (:mod:`sb3_acer.augmentation`); 0 (default) is none. The
        on-policy update, acting and evaluation see the observations as they are
    :param action_noise: Not supported: ACER acts with its stochastic policy, which is the recorded mu
    :param replay_buffer_class: Replay buffer class (a ``TrajectoryReplayBuffer``); by default chosen from the
        observation space
    :param replay_buffer_kwargs: Keyword arguments of the replay buffer
    :param stats_window_size: Window size for the rollout logging, in episodes
    :param tensorboard_log: The log location for tensorboard (if None, no logging)
    :param policy_kwargs: Additional arguments of the policy on creation
    :param verbose: 0 no output, 1 info messages, 2 debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run; "auto" uses the GPU if possible
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
        "MlpLstmPolicy": MlpLstmPolicy,
        "CnnLstmPolicy": CnnLstmPolicy,
        "MultiInputLstmPolicy": MultiInputLstmPolicy,
    }
    policy: ACERPolicy
    replay_buffer: TrajectoryReplayBuffer

    def __init__(
        self,
        policy: str | type[ACERPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 7e-4,
        n_steps: int = 20,
        buffer_size: int = 20_000,
        batch_size: int = 16,
        replay_ratio: float = 4.0,
        replay_start: int = 1_000,
        gamma: float = 0.99,
        ent_coef: float = 0.01,
        q_coef: float = 0.5,
        max_grad_norm: float = 10.0,
        truncation_clip: float = 10.0,
        trust_region: bool = True,
        trust_region_delta: float = 1.0,
        trust_region_space: str = "statistics",
        average_decay: float = 0.99,
        target_kl: float | None = None,
        n_sdn_samples: int = 5,
        n_correction_samples: int = 1,
        lstm_burn_in: int = 0,
        random_shift: int = 0,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[TrajectoryReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        check_arguments(
            n_steps=n_steps,
            batch_size=batch_size,
            replay_ratio=replay_ratio,
            replay_start=replay_start,
            truncation_clip=truncation_clip,
            trust_region_delta=trust_region_delta,
            trust_region_space=trust_region_space,
            average_decay=average_decay,
            target_kl=target_kl,
            n_sdn_samples=n_sdn_samples,
            n_correction_samples=n_correction_samples,
            action_noise=action_noise,
            buffer_size=buffer_size,
            lstm_burn_in=lstm_burn_in,
            random_shift=random_shift,
        )
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=0,  # ACER always acts with pi: no random warm-up (mu must be the acting policy)
            batch_size=batch_size,
            gamma=gamma,
            train_freq=(n_steps, "step"),
            gradient_steps=1,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            n_steps=1,  # SB3's n-step returns: not ACER's trajectory length, which is set below
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=True,
            seed=seed,
            sde_support=False,
            supported_action_spaces=None,  # checked in _setup_model, with a ValueError
        )
        self.n_steps = n_steps
        self.replay_ratio = replay_ratio
        self.replay_start = replay_start
        self.ent_coef = ent_coef
        self.q_coef = q_coef
        self.max_grad_norm = max_grad_norm
        self.truncation_clip = truncation_clip
        self.trust_region = trust_region
        self.trust_region_delta = trust_region_delta
        self.trust_region_space = trust_region_space
        self.average_decay = average_decay
        self.target_kl = target_kl
        self.n_sdn_samples = n_sdn_samples
        self.n_correction_samples = n_correction_samples
        self.lstm_burn_in = lstm_burn_in
        self.random_shift = random_shift
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        # ``ACER.load(path, n_steps=k, ...)`` sets the overrides in ``__dict__`` after ``__init__``: check them again
        check_arguments(
            n_steps=self.n_steps,
            batch_size=self.batch_size,
            replay_ratio=self.replay_ratio,
            replay_start=self.replay_start,
            truncation_clip=self.truncation_clip,
            trust_region_delta=self.trust_region_delta,
            trust_region_space=self.trust_region_space,
            average_decay=self.average_decay,
            target_kl=self.target_kl,
            n_sdn_samples=self.n_sdn_samples,
            n_correction_samples=self.n_correction_samples,
            action_noise=self.action_noise,
            buffer_size=self.buffer_size,
            lstm_burn_in=self.lstm_burn_in,
            random_shift=self.random_shift,
        )
        if not isinstance(self.action_space, (spaces.Discrete, spaces.Box)):
            raise ValueError(f"ACER supports Discrete and Box action spaces, got {self.action_space}")
        if self.trust_region_space == "probabilities" and not isinstance(self.action_space, spaces.Discrete):
            raise ValueError(
                f"trust_region_space='probabilities' needs a Discrete action space, got {self.action_space} "
                "(use 'statistics': the Gaussian's mean and log-std)"
            )
        #: the image observations (key, or None for a Box space) and whether each is channel-first, for random_shift
        self._image_layout = shifted_images(self.observation_space, self.random_shift)
        if self.buffer_size // self.n_envs < self.n_steps:
            raise ValueError(
                f"buffer_size={self.buffer_size} holds {self.buffer_size // self.n_envs} steps per env, "
                f"fewer than n_steps={self.n_steps}"
            )
        # by default from the observations (frame stacks: one frame per step); the kwargs are saved with the model.
        # Chosen before SB3's _setup_model, which would otherwise pick its (n-step) ReplayBuffer.
        self.replay_buffer_class, self.replay_buffer_kwargs = select_replay_buffer(
            self.replay_buffer_class, self.replay_buffer_kwargs, self.env, self.observation_space
        )
        if not issubclass(self.replay_buffer_class, TrajectoryReplayBuffer):
            raise ValueError(f"ACER needs a TrajectoryReplayBuffer, got replay_buffer_class={self.replay_buffer_class}")
        self._setup_recurrence()
        with warnings.catch_warnings():
            # SB3 (2.x) reads ``self.n_steps`` as its n-step return horizon and warns that it is ignored with a custom
            # buffer class; here ``n_steps`` is ACER's trajectory length, which the trajectory buffer does not take
            warnings.filterwarnings("ignore", message=r"`n_steps=\d+` is ignored because a custom `replay_buffer_class`")
            # learning-rate schedule, seeding, the replay buffer and the policy, on its device
            super()._setup_model()
        #: the action-space specific terms of an update (Algorithm 2 or 3), chosen once
        self._terms = discrete_terms if isinstance(self.action_space, spaces.Discrete) else continuous_terms
        # one train() per segment of n_steps steps; derived here, not saved, so that a load-time n_steps override holds
        self.train_freq = TrainFreq(self.n_steps, TrainFrequencyUnit.STEP)  # type: ignore[assignment]
        self._last_behaviour_stats: np.ndarray | None = None

    def _setup_recurrence(self) -> None:
        """LSTM policies: the replay stores each step's state; the acting state starts at zero."""
        recurrent = isinstance(self.policy_class, type) and issubclass(self.policy_class, ACERLstmPolicy)
        if self.lstm_burn_in != 0 and not recurrent:
            raise ValueError(f"lstm_burn_in={self.lstm_burn_in} needs an LSTM policy, got {self.policy_class.__name__}")
        if recurrent:
            assert isinstance(self.policy_class, type) and issubclass(self.policy_class, ACERLstmPolicy)
            assert self.replay_buffer_class is not None
            parameters = inspect.signature(self.replay_buffer_class.__init__).parameters
            if "lstm_state_shape" not in parameters and not any(p.kind is p.VAR_KEYWORD for p in parameters.values()):
                raise ValueError(
                    f"{self.policy_class.__name__} needs a replay buffer that stores LSTM states (lstm_state_shape): "
                    f"replay_buffer_class={self.replay_buffer_class.__name__} cannot"
                )
            self.replay_buffer_kwargs["lstm_state_shape"] = self.policy_class.state_shape(self.policy_kwargs)
        #: the LSTM state after the last step of every env, whether each env's next step starts an episode, and the
        #: state the last step was acted from (None for feedforward policies)
        self._lstm_states: tuple[th.Tensor, th.Tensor] | None = None
        self._episode_starts: np.ndarray | None = None
        self._last_lstm_input: np.ndarray | None = None

    # ------------------------------------------------------------------ acting and storing

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        Act with pi (never a random warm-up nor action noise), recording its statistics as mu.

        :return: the action sent to the env (Box: clipped to the bounds) and the action to store
            (Box: exactly the sample in ``[-1, 1]`` space whose density mu describes)
        """
        assert self._last_obs is not None, "self._last_obs was not set"
        # the VecEnv's batch as it is, as in A2C's collect_rollouts (``obs_to_tensor`` also copies and checks the shape)
        obs_tensor = obs_as_tensor(self._last_obs, self.device)
        with th.no_grad():
            if isinstance(self.policy, ACERLstmPolicy):
                actions, behaviour_stats = self._act_recurrent(obs_tensor, n_envs)
            else:
                actions, behaviour_stats = self.policy.act(obs_tensor)
        self._last_behaviour_stats = behaviour_stats.cpu().numpy()
        buffer_actions = actions.cpu().numpy()
        if isinstance(self.action_space, spaces.Box):
            clipped = np.clip(buffer_actions, -1.0, 1.0).reshape(n_envs, *self.action_space.shape)
            return self.policy.unscale_action(clipped).astype(self.action_space.dtype), buffer_actions
        return buffer_actions, buffer_actions

    def _act_recurrent(self, obs: TensorObs, n_envs: int) -> tuple[th.Tensor, th.Tensor]:
        """
        Act with an LSTM policy: carry each env's state from the previous step (zero where an episode starts) and
        record the state the step is acted from, which the replay stores with the step.

        :return: actions and behaviour statistics
        """
        assert isinstance(self.policy, ACERLstmPolicy)
        if self._lstm_states is None or self._episode_starts is None:
            self._lstm_states, self._episode_starts = self.policy.initial_state(n_envs), np.ones(n_envs, dtype=np.float32)
        starts = th.as_tensor(self._episode_starts, dtype=th.float32, device=self.device)
        actions, behaviour_stats, state_in, self._lstm_states = self.policy.act_recurrent(obs, self._lstm_states, starts)
        self._last_lstm_input = self.policy.state_to_stored(state_in).cpu().numpy()  # (n_envs, 2, n_layers, H)
        return actions, behaviour_stats

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        # SB3 handles terminal and unnormalised observations; the buffer takes mu from here
        assert isinstance(replay_buffer, TrajectoryReplayBuffer)
        assert self._last_behaviour_stats is not None
        replay_buffer.record_behaviour(self._last_behaviour_stats, self._last_lstm_input)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        self._episode_starts = np.asarray(dones, dtype=np.float32)  # the next step of an env that is done starts anew

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        rollout = super().collect_rollouts(
            env, callback, train_freq, replay_buffer, action_noise, learning_starts, log_interval
        )
        if not rollout.continue_training:
            # A callback stopped training after env.step() and before the step was stored: the env
            # is past the stored data. Close the open episodes; the next learn() resets the env.
            self.replay_buffer.close_episodes()
            self._last_obs = None  # type: ignore[assignment]
        return rollout

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        env_reset = reset_num_timesteps or self._last_obs is None
        if env_reset and self.replay_buffer is not None:
            # SB3 resets the env here without an episode end: the stored episodes are cut
            self.replay_buffer.close_episodes()
        if env_reset:  # and the LSTM starts anew
            self._lstm_states, self._episode_starts = None, None
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def learn(
        self: SelfACER,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "ACER",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfACER:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    # ------------------------------------------------------------------ training

    def train(self, gradient_steps: int, batch_size: int) -> None:
        """
        One update on the segment just collected, then ``Poisson(replay_ratio)`` updates on
        replayed segments once ``replay_start`` steps were collected (Algorithm 1), their images shifted at random
        with ``random_shift``; with ``target_kl``, the replayed updates stop once the policy moved too far.
        """
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        env = self._vec_normalize_env
        batches = [self.replay_buffer.latest(self.n_steps, env)]
        burn_in = self.lstm_burn_in
        if (
            self.replay_ratio > 0
            and self.num_timesteps >= self.replay_start
            and self.replay_buffer.can_sample(self.n_steps + burn_in)
        ):
            n_replayed = np.random.poisson(self.replay_ratio)
            replayed = [self.replay_buffer.sample(batch_size, env, self.n_steps, burn_in) for _ in range(n_replayed)]
            batches += [shift_batch(batch, self._image_layout, self.random_shift) for batch in replayed]
        latest = batches[0]
        updates = []
        for batch in batches:
            updates.append(self._update(batch))
            if self.target_kl is None and len(updates) < len(batches):
                continue  # without a limit the KL is only logged, after the last update
            kl_to_behaviour = self._kl_to_behaviour(latest)
            if self.target_kl is not None and kl_to_behaviour > 1.5 * self.target_kl:
                break
        diagnostics = np.mean(updates, axis=0)
        self._n_updates += len(updates)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/updates_per_train", len(updates))
        self.logger.record("train/updates_skipped", len(batches) - len(updates))
        self.logger.record("train/kl_to_behaviour", kl_to_behaviour)
        for name, value in zip(DIAGNOSTICS, diagnostics, strict=True):
            self.logger.record(f"train/{name}", float(value))

    def _kl_to_behaviour(self, latest: TrajectorySamples) -> float:
        """
        How far the updates of this ``train()`` call moved the policy where the agent acts now.

        :param latest: the segment just collected, whose mu is the policy the call started with
        :return: ``KL[mu || pi]``, the mean over the segment's ``T * B`` states
        """
        self.policy.set_training_mode(False)  # a measurement: no dropout, no update of batch-norm statistics
        with th.no_grad():
            stats_all, _ = self.policy.batch_statistics(latest)
            # (T, B, p_mu) -> (T * B, p_mu)
            behaviour_stats = latest.behaviour_stats.reshape(latest.n_rows, -1)
            kl = self.policy.distribution.behaviour_kl(behaviour_stats, stats_all[: latest.n_rows])
        self.policy.set_training_mode(True)
        return float(kl.mean())

    def _update(self, batch: TrajectorySamples) -> np.ndarray:
        """
        One ACER update (Algorithm 2 for Discrete actions, Algorithm 3 for Box actions).

        The gradient ``g`` w.r.t. the statistics ``phi`` (see :mod:`sb3_acer.distributions`) of every state is the
        bias-corrected policy gradient plus ``ent_coef`` times the entropy gradient; it is projected
        row by row onto the trust region of the average policy, then back-propagated from ``phi``
        into the network as the mean over the ``T * B`` states.

        :return: the values of ``DIAGNOSTICS``
        """
        distribution = self.policy.distribution
        n_rows = batch.n_rows
        # One forward pass over the segment, bootstrap and terminal observations (T * B + B + K rows), and the
        # average network's over the segment steps
        stats_all, latent_all, average_stats = self.policy.batch_statistics_and_average(batch)
        stats = stats_all[:n_rows]
        phi = stats.detach()  # the statistics on which g, k and z live
        terms = self._terms(
            self.policy,
            batch,
            phi,
            stats_all,
            latent_all,
            self.gamma,
            self.truncation_clip,
            self.n_sdn_samples,
            self.n_correction_samples,
        )
        surrogate, q_taken, q_ret, critic_loss, ratio = (
            terms.surrogate,
            terms.q_taken,
            terms.q_ret,
            terms.critic_loss,
            terms.ratio,
        )

        entropy = distribution.entropy(phi)
        # g: gradient w.r.t. phi of each state's objective truncated + correction + ent_coef * entropy
        g = terms.surrogate_grad + self.ent_coef * distribution.entropy_gradient(phi)  # (T * B, p)
        kl = distribution.kl(average_stats, phi)
        z, active = self._trust_region_step(g, terms, phi, average_stats)  # (T * B, p), (T * B,)

        # the gradient of -mean_t(z_t . phi_t) + q_coef * critic_loss: the projected step z back-propagated from phi
        # into the network as a mean over the T * B states, and the critic's gradient
        self.policy.optimizer.zero_grad(set_to_none=True)
        th.autograd.backward([stats, self.q_coef * critic_loss], [-z / n_rows, None])
        grad_norm = clip_grad_norm_(self.policy.optimizer.param_groups[0]["params"], self.max_grad_norm)
        with th.no_grad():
            diagnostics = {
                "policy_loss": -surrogate.truncated.mean(),
                "bias_correction": -surrogate.correction.mean(),
                "q_loss": critic_loss,
                "entropy": entropy.mean(),
                "truncated_weight": surrogate.truncated_weight.mean(),
                "ratio_above_c": (ratio > self.truncation_clip).float().mean(),
                "kl_to_average": kl.mean(),
                "trust_region_adjustment": (g - z).norm(dim=-1).mean(),
                "trust_region_active": active.float().mean(),  # the share of states where it binds
                "explained_variance": explained_variance(q_taken.flatten(), q_ret.flatten()),
                "grad_norm": grad_norm,
                "q_ret": q_ret.mean(),
            }
            values = th.stack([diagnostics[name] for name in DIAGNOSTICS]).cpu().numpy()
        non_finite = [name for name, value in zip(DIAGNOSTICS, values, strict=True) if not np.isfinite(value)]
        if non_finite:
            raise ValueError(
                f"ACER update stopped before the optimizer step: non-finite {', '.join(non_finite)} "
                f"(n_updates={self._n_updates}); lower the learning rate or check the rewards and observations"
            )
        self.policy.optimizer.step()
        self.policy.update_average(self.average_decay)
        return values

    def _trust_region_step(
        self, g: th.Tensor, terms: UpdateTerms, phi: th.Tensor, average_stats: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        The step ``z`` and where the trust region bound, read from ``trust_region`` and ``trust_region_space`` at each
        update (not fixed at setup: setting them on a built model takes effect at the next update).

        :return: ``z`` ``(T * B, p)`` and whether the projection changed each state's gradient ``(T * B,)``
        """
        if not self.trust_region:  # the step is g itself; it never binds
            return g, th.zeros(g.shape[0], dtype=th.bool, device=g.device)
        if self.trust_region_space == "probabilities":
            return self._project_probabilities(g, terms, phi, average_stats)
        return self._project_statistics(g, terms, phi, average_stats)

    def _project_statistics(
        self, g: th.Tensor, terms: UpdateTerms, phi: th.Tensor, average_stats: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        """Eq. 12 on the distribution's statistics ``phi`` (Categorical: logits; Gaussian: mean and log-std)."""
        distribution = self.policy.distribution
        k = distribution.kl_gradient(average_stats, phi)  # (T * B, p)
        z = trust_region_projection(g, k, self.trust_region_delta)
        return z, (g != z).any(dim=-1)

    def _project_probabilities(
        self, g: th.Tensor, terms: UpdateTerms, phi: th.Tensor, average_stats: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        """Eq. 12 on the probability vector of a Categorical policy (the paper's discrete example, Baselines')."""
        distribution = self.policy.distribution
        assert isinstance(distribution, CategoricalLogits) and terms.log_prob_grad is not None
        # G: gradient w.r.t. log pi (as coordinates) of truncated + correction + ent_coef * entropy, (T * B, n_actions)
        log_prob_grad = terms.log_prob_grad + self.ent_coef * distribution.entropy_log_prob_gradient(phi)
        return probability_trust_region(
            log_prob_grad, distribution.log_probs(phi), distribution.log_probs(average_stats), self.trust_region_delta
        )

    # ------------------------------------------------------------------ saving

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfACER],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfACER:
        """
        ``BaseAlgorithm.load``, with a ``ValueError`` naming the file when it is damaged (truncated, corrupted, not an
        SB3 zip). Overrides in ``kwargs`` are checked like constructor arguments, and ``train_freq`` follows ``n_steps``.

        :param path: path of the saved model (a zip file)
        :param env: the env to run the loaded model on (checked against the saved spaces)
        :param device: device of the loaded model
        :param custom_objects: objects to use instead of the saved ones, as in SB3
        :param print_system_info: print the saving and loading systems
        :param force_reset: reset the env before the next ``learn()``
        :param kwargs: attributes to override, e.g. ``n_steps``, ``replay_start``, ``buffer_size``
        :return: the loaded model
        """
        try:
            return super().load(  # type: ignore[return-value]
                path, env, device, custom_objects, print_system_info=print_system_info, force_reset=force_reset, **kwargs
            )
        except (zipfile.BadZipFile, EOFError, pickle.UnpicklingError, json.JSONDecodeError, KeyError, RuntimeError) as error:
            raise ValueError(
                f"Cannot load an ACER model from {path!r}: the file is damaged or not a saved model "
                f"({type(error).__name__}: {error})"
            ) from error

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """
        Load a replay buffer saved with ``save_replay_buffer``, checked against this model.

        :param path: path of the pickled replay buffer
        :param truncate_last_traj: close the open episode of every env (its newest step becomes a truncation,
            bootstrapped from the observation that followed it), as SB3 does for ``HerReplayBuffer``: the
            env this model steps next is not where the saved episodes stopped, so the next stored step must not
            be taken for their successor. ``False`` only when the env goes on exactly from the saved episodes.
        :raises ValueError: if the file cannot be read or holds a buffer that does not fit this model
        """
        try:
            buffer = load_from_pkl(path, self.verbose)
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, IndexError, TypeError, ValueError) as error:
            raise ValueError(f"Cannot read a replay buffer from {path!r}: {type(error).__name__}: {error}") from error
        buffer = check_replay_buffer(buffer, self.observation_space, self.action_space, self.n_envs, source=repr(path))
        buffer.device = self.device
        self.replay_buffer = buffer
        if truncate_last_traj:
            buffer.close_episodes()

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "_last_behaviour_stats",
            "_terms",
            "_lstm_states",
            "_episode_starts",
            "_last_lstm_input",
            "_image_layout",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer"], []

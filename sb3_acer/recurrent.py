"""
Recurrent ACER policies: an LSTM between the features extractor and the policy and critic MLPs.

One LSTM is shared by the policy head and the critic (as in Stable-Baselines 2's recurrent ACER). Its state is
carried across the steps of every env while acting and reset at episode starts; the replay stores, with each step,
the state the step was acted from (:class:`~sb3_acer.buffers.TrajectoryReplayBuffer` with ``lstm_state_shape``):

* a replayed segment starts from the stored state of its first step, optionally refreshed by ``lstm_burn_in``
  steps unrolled before it without gradient (R2D2's burn-in), and resets the state at episode starts inside it;
* the on-policy segment starts from the exact state used while acting, so rho = 1 there;
* the average policy network has its own LSTM (averaged like every other parameter of the policy head): it starts
  from the same stored state as the online network (burn-in included, with its own weights) and unrolls its own
  state over the segment, so the KL of the trust region compares the two networks on the same history.

Shapes: a state is ``(h, c)``, each ``(n_lstm_layers, n_envs, lstm_hidden_size)`` as in sb3-contrib's
``RecurrentPPO``; the replay keeps ``(2, n_lstm_layers, lstm_hidden_size)`` float32 per step and env.
"""

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, NatureCNN
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_acer.buffers import TrajectorySamples
from sb3_acer.policies import ACERPolicy

LSTMState = tuple[th.Tensor, th.Tensor]


def unroll(
    lstm: nn.LSTM, features: th.Tensor, episode_starts: th.Tensor, state: LSTMState, keep_states: bool = False
) -> tuple[th.Tensor, LSTMState, list[LSTMState]]:
    """
    Run an LSTM over a window of steps, resetting the state to zero before every step that starts an episode.

    :param lstm: the LSTM
    :param features: inputs, ``(S, B, F)``
    :param episode_starts: 1.0 where step ``s`` starts an episode, ``(S, B)``
    :param state: the state before step 0, ``(h, c)`` each ``(n_layers, B, H)``
    :param keep_states: also return the state after every step
    :return: the outputs ``(S, B, H)``, the state after the last step, and the states after each step (if kept)
    """
    if not keep_states and not bool(episode_starts.any()):
        outputs, state = lstm(features, state)  # one call over the window: no reset inside
        return outputs, state, []
    outputs_list, states = [], []
    for step in range(features.shape[0]):
        keep = (1.0 - episode_starts[step]).view(1, -1, 1)  # (B,) -> (1, B, 1)
        output, state = lstm(features[step : step + 1], (state[0] * keep, state[1] * keep))
        outputs_list.append(output[0])
        if keep_states:
            states.append(state)
    return th.stack(outputs_list), state, states


class ACERLstmPolicy(ACERPolicy):
    """
    ACER policy with an LSTM (see the module docstring), for ``Discrete`` and ``Box`` actions.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule
    :param lstm_hidden_size: Number of hidden units of each LSTM layer
    :param n_lstm_layers: Number of LSTM layers
    :param lstm_kwargs: Further keyword arguments of ``nn.LSTM``
    :param kwargs: The arguments of :class:`~sb3_acer.policies.ACERPolicy` (``net_arch`` is the MLPs after the LSTM)
    """

    #: ACER carries, stores and replays the LSTM state of this policy
    recurrent = True

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        lstm_hidden_size: int = 64,
        n_lstm_layers: int = 1,
        lstm_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        for name, value in (("lstm_hidden_size", lstm_hidden_size), ("n_lstm_layers", n_lstm_layers)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        self.lstm_hidden_size = int(lstm_hidden_size)
        self.n_lstm_layers = int(n_lstm_layers)
        self.lstm_kwargs = lstm_kwargs or {}
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    @staticmethod
    def state_shape(policy_kwargs: dict[str, Any]) -> tuple[int, int, int]:
        """
        The shape of one stored state, from the policy's keyword arguments (before the policy exists).

        :param policy_kwargs: the keyword arguments the policy is built with
        :return: ``(2, n_lstm_layers, lstm_hidden_size)``
        """
        return 2, int(policy_kwargs.get("n_lstm_layers", 1)), int(policy_kwargs.get("lstm_hidden_size", 64))

    def _build_recurrence(self, features_dim: int) -> int:
        if not self.share_features_extractor:
            raise ValueError(
                f"share_features_extractor={self.share_features_extractor}: LSTM policies share their features "
                "extractor and LSTM between the policy and the critic"
            )
        self.lstm = nn.LSTM(features_dim, self.lstm_hidden_size, num_layers=self.n_lstm_layers, **self.lstm_kwargs)
        if self.ortho_init:  # as sb3-contrib's RecurrentPPO: orthogonal weights, zero biases
            for name, param in self.lstm.named_parameters():
                if "bias" in name:
                    nn.init.constant_(param, 0.0)
                elif "weight" in name:
                    nn.init.orthogonal_(param, gain=1.0)
        return self.lstm_hidden_size

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(lstm_hidden_size=self.lstm_hidden_size, n_lstm_layers=self.n_lstm_layers, lstm_kwargs=self.lstm_kwargs)
        )
        return data

    # ------------------------------------------------------------------ states

    def initial_state(self, n_envs: int) -> LSTMState:
        """
        :param n_envs: number of envs
        :return: the zero state, ``(h, c)`` each ``(n_lstm_layers, n_envs, lstm_hidden_size)``
        """
        zeros = th.zeros(self.n_lstm_layers, n_envs, self.lstm_hidden_size, device=self.device)
        return zeros, zeros.clone()

    @staticmethod
    def stored_to_state(stored: th.Tensor) -> LSTMState:
        """
        :param stored: states as the replay keeps them, ``(B, 2, n_layers, H)``
        :return: ``(h, c)`` each ``(n_layers, B, H)``
        """
        # (B, 2, n_layers, H) -> (2, n_layers, B, H)
        state = stored.permute(1, 2, 0, 3).contiguous()
        return state[0], state[1]

    @staticmethod
    def state_to_stored(state: LSTMState) -> th.Tensor:
        """
        :param state: ``(h, c)`` each ``(n_layers, B, H)``
        :return: ``(B, 2, n_layers, H)``, as the replay keeps them
        """
        # 2 x (n_layers, B, H) -> (2, n_layers, B, H) -> (B, 2, n_layers, H)
        return th.stack(state).permute(2, 0, 1, 3)

    # ------------------------------------------------------------------ acting

    def act_recurrent(
        self, obs: PyTorchObs, state: LSTMState, episode_starts: th.Tensor, deterministic: bool = False
    ) -> tuple[th.Tensor, th.Tensor, LSTMState, LSTMState]:
        """
        One step of every env: reset the state where an episode starts, act with pi, return mu and the states.

        :param obs: observations, ``(N, ...)``
        :param state: the state after the previous step, ``(h, c)`` each ``(n_layers, N, H)``
        :param episode_starts: 1.0 where this step starts an episode, ``(N,)``
        :param deterministic: take the mode instead of sampling
        :return: actions, behaviour statistics, the state this step was acted from (after the reset) and the next state
        """
        features = self.extract_features(obs, self.features_extractor)
        keep = (1.0 - episode_starts.float()).view(1, -1, 1)  # (N,) -> (1, N, 1)
        state_in = (state[0] * keep, state[1] * keep)
        assert self.lstm is not None
        output, state_out = self.lstm(features.unsqueeze(0), state_in)  # (N, F) -> (1, N, F)
        stats = self.distribution.statistics(self.action_net(self.mlp_extractor.forward_actor(output[0])))
        actions = self.distribution.mode(stats) if deterministic else self.distribution.sample(stats)
        return actions, self.distribution.behaviour_statistics(stats), state_in, state_out

    def predict(  # type: ignore[override]
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Actions and the next LSTM state, with the signature and semantics of sb3-contrib's ``RecurrentPPO.predict``.

        :param observation: observations, one per env (or a single one)
        :param state: the last state returned, ``(h, c)`` each ``(n_lstm_layers, n_envs, lstm_hidden_size)``; None at
            the start
        :param episode_start: 1 where the observation starts an episode (the state is reset there), ``(n_envs,)``
        :param deterministic: take the mode instead of sampling
        :return: the actions (Box: rescaled to the bounds) and the next state
        """
        self.set_training_mode(False)
        obs_tensor, vectorized_env = self.obs_to_tensor(observation)
        n_envs = (next(iter(obs_tensor.values())) if isinstance(obs_tensor, dict) else obs_tensor).shape[0]
        if state is None:
            state = tuple(np.zeros((self.n_lstm_layers, n_envs, self.lstm_hidden_size), dtype=np.float32) for _ in "hc")
        if episode_start is None:
            episode_start = np.zeros(n_envs, dtype=np.float32)
        with th.no_grad():
            state_tensor = (th.as_tensor(state[0], device=self.device), th.as_tensor(state[1], device=self.device))
            starts = th.as_tensor(np.asarray(episode_start, dtype=np.float32).reshape(n_envs), device=self.device)
            actions, _, _, next_state = self.act_recurrent(obs_tensor, state_tensor, starts, deterministic)
        actions_np = actions.cpu().numpy()
        action_shape = self.action_space.shape or ()
        if isinstance(self.action_space, spaces.Box):
            actions_np = self.unscale_action(np.clip(actions_np, -1.0, 1.0)).reshape((-1, *action_shape))
        else:
            actions_np = actions_np.reshape((-1, *action_shape))
        if not vectorized_env:
            actions_np = actions_np.squeeze(axis=0)
        return actions_np, (next_state[0].cpu().numpy(), next_state[1].cpu().numpy())

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        # without a state (e.g. ``policy(obs)``): every observation starts an episode
        n_envs = (next(iter(observation.values())) if isinstance(observation, dict) else observation).shape[0]
        starts = th.ones(n_envs, device=self.device)
        actions, _, _, _ = self.act_recurrent(observation, self.initial_state(n_envs), starts, deterministic)
        return actions if self.is_discrete else actions.clamp(-1.0, 1.0)

    # ------------------------------------------------------------------ a batch of segments

    def _window_start_state(
        self, lstm: nn.LSTM, features_extractor: BaseFeaturesExtractor, batch: TrajectorySamples
    ) -> LSTMState:
        """The state before the first segment step: the stored one, unrolled over the burn-in steps without gradient."""
        assert batch.lstm_states is not None and batch.episode_starts is not None, "the batch holds no LSTM states"
        state = self.stored_to_state(batch.lstm_states)
        n_burn_in = batch.episode_starts.shape[0] - batch.rewards.shape[0]
        if n_burn_in > 0:
            assert batch.burn_in_observations is not None
            with th.no_grad():
                features = self.extract_features(batch.burn_in_observations, features_extractor)
                # (L * B, F) -> (L, B, F)
                features = features.view(n_burn_in, -1, features.shape[-1])
                _, state, _ = unroll(lstm, features, batch.episode_starts[:n_burn_in], state)
        return state

    def batch_statistics(self, batch: TrajectorySamples) -> tuple[th.Tensor, th.Tensor]:
        """
        ``phi`` and the critic latent of every row of a batch, the LSTM unrolled over each segment from its stored
        (burnt-in) state: the segment steps, then the bootstrap observation one step after each segment, then the
        terminal observation of each truncated step, one step after that step.

        :param batch: segments with their stored states
        :return: ``phi`` ``(T * B + B + K, p)`` and the critic latent
        """
        assert self.lstm is not None and batch.episode_starts is not None
        n_steps, n_seg = batch.rewards.shape
        features_all = self.extract_features(batch.observations, self.features_extractor)
        segment, bootstrap, terminal = batch.split_rows(features_all)  # (T, B, F), (B, F), (K, F)
        state = self._window_start_state(self.lstm, self.features_extractor, batch)
        n_terminal = terminal.shape[0]
        outputs, last_state, step_states = unroll(
            self.lstm, segment, batch.episode_starts[-n_steps:], state, keep_states=n_terminal > 0
        )
        # the bootstrap observation follows the last step of its segment (its value is not used after an episode end)
        bootstrap_out, _ = self.lstm(bootstrap.unsqueeze(0), last_state)  # (B, F) -> (1, B, F)
        latents = [outputs.reshape(n_steps * n_seg, -1), bootstrap_out[0]]  # (T, B, H) -> (T * B, H)
        if n_terminal > 0:
            steps, segs = batch.truncated_index // n_seg, batch.truncated_index % n_seg  # flat t * B + b -> (t, b)
            # (T, n_layers, B, H) -> the state after each truncated step, (n_layers, K, H)
            h_after = th.stack([h for h, _ in step_states])[steps, :, segs].transpose(0, 1).contiguous()
            c_after = th.stack([c for _, c in step_states])[steps, :, segs].transpose(0, 1).contiguous()
            terminal_out, _ = self.lstm(terminal.unsqueeze(0), (h_after, c_after))
            latents.append(terminal_out[0])
        latent_pi, latent_vf = self.mlp_extractor(th.cat(latents))
        return self.distribution.statistics(self.action_net(latent_pi)), latent_vf

    def batch_average_statistics(self, batch: TrajectorySamples) -> th.Tensor:
        """
        ``phi_avg`` of the segment steps: the average network's own LSTM unrolled over each segment from the stored
        (burnt-in, with the average weights) state.

        :param batch: segments with their stored states
        :return: ``phi_avg``, ``(T * B, p)``
        """
        average = self.average_policy
        assert average.lstm is not None and batch.episode_starts is not None
        n_steps, n_seg = batch.rewards.shape
        with th.no_grad():
            features = self.extract_features(batch.segment_observations, average.features_extractor)
            state = self._window_start_state(average.lstm, average.features_extractor, batch)
            # (T * B, F) -> (T, B, F)
            outputs, _, _ = unroll(average.lstm, features.view(n_steps, n_seg, -1), batch.episode_starts[-n_steps:], state)
            # (T, B, H) -> (T * B, H)
            action_out = average.action_net(average.policy_net(outputs.reshape(n_steps * n_seg, -1)))
            return self.distribution.statistics(action_out, average.log_std)

    def batch_statistics_and_average(self, batch: TrajectorySamples) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """
        :meth:`batch_statistics` and :meth:`batch_average_statistics` (each network unrolls its own LSTM).

        :param batch: segments with their stored states
        :return: ``phi`` ``(T * B + B + K, p)``, the critic latent and ``phi_avg`` ``(T * B, p)``
        """
        return *self.batch_statistics(batch), self.batch_average_statistics(batch)


class ACERCnnLstmPolicy(ACERLstmPolicy):
    """Recurrent ACER policy with SB3's NatureCNN features extractor (images)."""

    def __init__(
        self, observation_space: spaces.Space, action_space: spaces.Space, lr_schedule: Schedule, **kwargs: Any
    ) -> None:
        kwargs.setdefault("features_extractor_class", NatureCNN)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)


class ACERMultiInputLstmPolicy(ACERLstmPolicy):
    """Recurrent ACER policy with SB3's CombinedExtractor (``spaces.Dict`` observations)."""

    def __init__(
        self, observation_space: spaces.Space, action_space: spaces.Space, lr_schedule: Schedule, **kwargs: Any
    ) -> None:
        kwargs.setdefault("features_extractor_class", CombinedExtractor)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)


MlpLstmPolicy = ACERLstmPolicy
CnnLstmPolicy = ACERCnnLstmPolicy
MultiInputLstmPolicy = ACERMultiInputLstmPolicy

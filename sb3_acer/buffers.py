"""
Trajectory replay for ACER.

Per env, a circular array over time of the steps in the order they happened: observation, action,
reward, ``terminated``, ``truncated`` and the behaviour policy's statistics (mu). The observation
that follows a step is the next row, except at an episode end (the env reset) and after the newest
step; the terminal observation of a truncated step is kept for the bootstrap value, and the
observation after the newest step is kept until it becomes the next row.

Samples are segments of ``n_steps`` consecutive steps of one env, time-major ``(T, B)``, that never
cross the write pointer (old and new data are not consecutive). Episode ends inside a segment are
marked by ``terminated`` / ``truncated``; a ``learn()`` seam is closed by :meth:`close_episodes`.

How the observations of the steps are kept is a pair of hooks, :meth:`TrajectoryReplayBuffer._store_observations`
and :meth:`TrajectoryReplayBuffer._observations_at`: this module stores them whole;
:class:`sb3_acer.frame_stack.FrameStackTrajectoryReplayBuffer` stores one frame per step of ``VecFrameStack``
observations and rebuilds the stacks.
"""

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

Obs = np.ndarray | dict[str, np.ndarray]
TensorObs = th.Tensor | dict[str, th.Tensor]


class TrajectorySamples(NamedTuple):
    """
    A batch of ``B`` segments of ``T`` steps, time-major.

    ``observations`` holds ``T * B + B + K`` rows: the segment steps (row ``t * B + b``), then the
    ``B`` bootstrap observations that follow each segment's last step, then the ``K`` terminal
    observations of the truncated steps (in the order of ``truncated_index``), so that one forward
    pass evaluates all of them.
    """

    observations: TensorObs
    actions: th.Tensor  # (T, B) integers, or (T, B, d)
    rewards: th.Tensor  # (T, B)
    terminated: th.Tensor  # (T, B) 1.0 where the episode terminated at t
    truncated: th.Tensor  # (T, B) 1.0 where the episode was cut (time limit, learn() seam) at t
    behaviour_stats: th.Tensor  # (T, B, p_mu)
    truncated_index: th.Tensor  # (K,) flat indices t * B + b of the truncated steps
    # recurrent policies only (a buffer with ``lstm_state_shape``), over the window of L burn-in steps then T steps:
    lstm_states: th.Tensor | None = None  # (B, 2, n_layers, H) the stored acting state of each window's first step
    episode_starts: th.Tensor | None = None  # (L + T, B) 1.0 where a step starts an episode (0 at the window's start)
    burn_in_observations: TensorObs | None = None  # L * B rows (l * B + b) of the burn-in steps, or None if L = 0

    @property
    def n_rows(self) -> int:
        """``T * B``: the number of segment steps, the first rows of ``observations``."""
        return self.rewards.numel()

    @property
    def segment_observations(self) -> TensorObs:
        """The observations of the ``T * B`` segment steps, row ``t * B + b``."""
        n_rows = self.n_rows
        if isinstance(self.observations, dict):
            return {key: value[:n_rows] for key, value in self.observations.items()}
        return self.observations[:n_rows]

    def split_rows(self, values: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """
        A quantity computed on every row of ``observations``, split by the kind of row.

        :param values: one value per row, ``(T * B + B + K, ...)``
        :return: the segment steps ``(T, B, ...)``, the bootstrap observations ``(B, ...)`` (row ``b`` follows the
            last step of segment ``b``) and the terminal observations of the truncated steps ``(K, ...)`` (in the order
            of ``truncated_index``)
        """
        n_steps, n_seg = self.rewards.shape
        n_rows = n_steps * n_seg
        # (T * B, ...) -> (T, B, ...)
        segment = values[:n_rows].view(n_steps, n_seg, *values.shape[1:])
        return segment, values[n_rows : n_rows + n_seg], values[n_rows + n_seg :]


def _map_obs(fn: Any, *obs: Any) -> Any:
    """Apply ``fn`` to array observations, or key by key to dict observations."""
    if isinstance(obs[0], dict):
        return {key: fn(*(o[key] for o in obs)) for key in obs[0]}
    return fn(*obs)


def _env_obs(obs: Obs, env_idx: int, template: Obs) -> Obs:
    """A copy of the observation of one env, shaped like one env's entry of ``template`` ``(n_envs, ...)``."""
    return _map_obs(lambda o, tp: np.array(o[env_idx]).reshape(tp.shape[1:]), obs, template)


def _check_finite(quantities: dict[str, Any], n_envs: int) -> None:
    """
    Raise ``ValueError`` naming the env and the quantity if a floating-point value of a step is NaN or infinite.

    :param quantities: name -> per-env values ``(n_envs, ...)`` (dict observations: per key)
    :param n_envs: number of envs
    """
    for name, value in quantities.items():
        items = value.items() if isinstance(value, dict) else [(None, value)]
        for key, array in items:
            array = np.asarray(array)
            if not np.issubdtype(array.dtype, np.floating):
                continue
            finite = np.isfinite(array.reshape(n_envs, -1)).all(axis=1)
            if not finite.all():
                env_idx = int(np.flatnonzero(~finite)[0])
                what = name if key is None else f"{name}[{key!r}]"
                raise ValueError(
                    f"non-finite {what} from env {env_idx}: {array.reshape(n_envs, -1)[env_idx].tolist()}; "
                    "the step was not stored (wrap the env in VecCheckNan to find where it comes from)"
                )


class TrajectoryReplayBuffer(ReplayBuffer):
    """
    Episodic trajectory replay buffer storing the behaviour policy mu with every step.

    :param buffer_size: Max number of transitions, over all envs
    :param observation_space: Observation space
    :param action_space: Action space
    :param device: PyTorch device of the sampled tensors
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: Not supported (SB3's variant loses terminal observations): must be False
    :param handle_timeout_termination: Must be True: truncations are always bootstrapped
    :param behaviour_dim: Number of mu statistics per step (log-probabilities of every discrete
        action, or a Gaussian mean and log-std); by default derived from the action space
    :param lstm_state_shape: Shape of the recurrent state stored with every step (the state the step was acted from),
        ``(2, n_lstm_layers, lstm_hidden_size)`` for ACER's LSTM policies; None stores no state
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        behaviour_dim: int | None = None,
        lstm_state_shape: tuple[int, ...] | None = None,
    ) -> None:
        if optimize_memory_usage:
            raise ValueError("optimize_memory_usage=True is not supported: it loses terminal observations")
        if not handle_timeout_termination:
            raise ValueError("handle_timeout_termination=False is not supported: truncations are bootstrapped")
        # BaseBuffer, not ReplayBuffer.__init__: no next-observation array is allocated
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.buffer_size = max(buffer_size // n_envs, 1)
        self.optimize_memory_usage = False
        self.handle_timeout_termination = True
        if behaviour_dim is None:
            behaviour_dim = int(action_space.n) if isinstance(action_space, spaces.Discrete) else 2 * self.action_dim
        self.behaviour_dim = behaviour_dim
        self._allocate_observations()
        action_shape = () if isinstance(action_space, spaces.Discrete) else (self.action_dim,)
        action_dtype = np.int64 if isinstance(action_space, spaces.Discrete) else np.float32
        self.actions = np.zeros((self.buffer_size, self.n_envs, *action_shape), dtype=action_dtype)
        self.rewards = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.terminated = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.truncated = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.behaviour_stats = np.zeros((self.buffer_size, self.n_envs, behaviour_dim), dtype=np.float32)
        self.lstm_state_shape = None if lstm_state_shape is None else tuple(int(n) for n in lstm_state_shape)
        #: the recurrent state each step was acted from, (buffer_size, n_envs, *lstm_state_shape), or None
        self.lstm_states: np.ndarray | None = None
        if self.lstm_state_shape is not None:
            self.lstm_states = np.zeros((self.buffer_size, self.n_envs, *self.lstm_state_shape), dtype=np.float32)
        self._pending_lstm_states: np.ndarray | None = None
        #: the observation after the newest step of each env (becomes the next row)
        self.next_observation: Obs = self._empty_obs((self.n_envs,))
        #: terminal observations of truncated steps, keyed by (row, env)
        self.terminal_observations: dict[tuple[int, int], Obs] = {}
        self._pending_behaviour_stats: np.ndarray | None = None

    def record_behaviour(self, behaviour_stats: np.ndarray, lstm_states: np.ndarray | None = None) -> None:
        """
        Record mu of the step about to be added, for an ``add()`` call without ``behaviour_stats``
        (SB3's ``_store_transition`` calls ``add`` with the ReplayBuffer signature).

        :param behaviour_stats: ``(n_envs, behaviour_dim)``
        :param lstm_states: the recurrent states the step was acted from, ``(n_envs, *lstm_state_shape)``
        """
        self._pending_behaviour_stats = behaviour_stats
        self._pending_lstm_states = lstm_states

    def _allocate_observations(self) -> None:
        """Allocate the storage of the step observations: one full observation per step and env."""
        self.observations: Obs = self._empty_obs((self.buffer_size, self.n_envs))  # type: ignore[assignment]

    def _store_observations(self, row: int, obs: Obs) -> None:
        """
        Store the observations of the step written at ``row`` (called first in :meth:`add`, before the
        flags of ``row`` are written: the flags of :attr:`newest` are still the previous step's).

        :param row: row of the step
        :param obs: observations ``x_t``, ``(n_envs, ...)``
        """

        def write(store: np.ndarray, value: np.ndarray) -> None:
            store[row] = np.asarray(value).reshape(store.shape[1:])

        _map_obs(write, self.observations, obs)

    def _observations_at(self, rows: np.ndarray, envs: np.ndarray) -> Obs:
        """
        The observations of stored steps, as a new (writable) array.

        :param rows: rows of the steps, ``(N,)``
        :param envs: their envs, ``(N,)``
        :return: ``(N, *obs_shape)`` (per key for dict observations)
        """
        return _map_obs(lambda store: store[rows, envs], self.observations)

    def _empty_obs(self, shape: tuple[int, ...]) -> Obs:
        space = self.observation_space
        if isinstance(space, spaces.Dict):
            return {key: np.zeros((*shape, *(sub.shape or ())), dtype=sub.dtype) for key, sub in space.spaces.items()}
        return np.zeros((*shape, *self.obs_shape), dtype=space.dtype)  # type: ignore[arg-type]

    @property
    def newest(self) -> int:
        """Row of the newest stored step."""
        return (self.pos - 1) % self.buffer_size

    def add(  # type: ignore[override]
        self,
        obs: Obs,
        next_obs: Obs,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
        behaviour_stats: np.ndarray | None = None,
    ) -> None:
        """
        Store one step of every env.

        :param obs: observations ``x_t``, ``(n_envs, ...)``
        :param next_obs: ``x_{t+1}``, the terminal observation where the episode ended
        :param action: actions exactly as sampled (Box: in ``[-1, 1]`` space, not clipped)
        :param reward: rewards ``(n_envs,)``
        :param done: episode ends ``(n_envs,)``
        :param infos: per-env infos (``TimeLimit.truncated`` tells truncation from termination)
        :param behaviour_stats: mu statistics of the acting policy, ``(n_envs, behaviour_dim)``
        """
        if behaviour_stats is None:
            behaviour_stats, self._pending_behaviour_stats = self._pending_behaviour_stats, None
        if behaviour_stats is None:
            raise ValueError(
                "TrajectoryReplayBuffer.add needs behaviour_stats (the acting policy mu): pass it or record_behaviour() first"
            )
        behaviour_stats = np.asarray(behaviour_stats, dtype=np.float32).reshape(self.n_envs, self.behaviour_dim)
        lstm_states, self._pending_lstm_states = self._pending_lstm_states, None
        if (lstm_states is None) != (self.lstm_states is None):
            raise ValueError(
                f"TrajectoryReplayBuffer with lstm_state_shape={self.lstm_state_shape} got "
                f"{'no' if lstm_states is None else 'an'} LSTM state with the step (record_behaviour(mu, lstm_states))"
            )
        # checked before anything is written: a step with a NaN or inf leaves the buffer as it was
        _check_finite({"observation": obs, "next observation": next_obs, "reward": reward, "mu": behaviour_stats}, self.n_envs)
        row = self.pos
        self._store_observations(row, obs)
        self.actions[row] = np.asarray(action).reshape(self.actions.shape[1:])
        self.rewards[row] = np.asarray(reward).reshape(self.n_envs)
        done = np.asarray(done, dtype=bool).reshape(self.n_envs)
        truncated = np.array([bool(d and info.get("TimeLimit.truncated", False)) for d, info in zip(done, infos)])
        self.terminated[row] = done & ~truncated
        self.truncated[row] = truncated
        self.behaviour_stats[row] = behaviour_stats
        if self.lstm_states is not None:
            self.lstm_states[row] = np.asarray(lstm_states, dtype=np.float32).reshape(self.lstm_states.shape[1:])
        if self.terminal_observations:  # the overwritten row's terminal observations go with it
            for env_idx in range(self.n_envs):
                self.terminal_observations.pop((row, env_idx), None)
        for cut_env in np.flatnonzero(truncated).tolist():
            # reshaped like a stored row: a Discrete observation comes as () per env, is stored as (1,)
            self.terminal_observations[(row, cut_env)] = _env_obs(next_obs, cut_env, self.next_observation)

        def copy_next(store: np.ndarray, value: np.ndarray) -> None:
            store[:] = np.asarray(value).reshape(store.shape)

        _map_obs(copy_next, self.next_observation, next_obs)
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    def extend(self, *args: Any, **kwargs: Any) -> None:
        """
        Not supported: SB3's ``extend`` adds rows without the behaviour policy mu; call :meth:`add` step by step
        with ``behaviour_stats``.

        :raises NotImplementedError: always
        """
        raise NotImplementedError(
            "TrajectoryReplayBuffer.extend is not supported: add steps one by one with add(..., behaviour_stats=mu)"
        )

    def close_episodes(self) -> None:
        """
        Mark the open episode of every env as truncated at its newest step (bootstrapped from the
        observation that followed it). Called when the env is reset outside of an episode end, at
        the start of ``learn()``: the next stored step does not follow the newest one.
        """
        if self.size() == 0:
            return
        row = self.newest
        for env_idx in range(self.n_envs):
            if not (self.terminated[row, env_idx] or self.truncated[row, env_idx]):
                self.truncated[row, env_idx] = 1.0
                self.terminal_observations[(row, env_idx)] = _env_obs(self.next_observation, env_idx, self.next_observation)

    def reset(self) -> None:
        super().reset()
        self.terminal_observations = {}

    def can_sample(self, n_steps: int) -> bool:
        """
        :param n_steps: segment length
        :return: whether a segment of ``n_steps`` steps is stored
        """
        return self.size() >= n_steps

    def sample(  # type: ignore[override]
        self, batch_size: int, env: VecNormalize | None = None, n_steps: int = 1, burn_in: int = 0
    ) -> TrajectorySamples:
        """
        Sample ``batch_size`` segments of ``n_steps`` consecutive steps of one env each, uniformly
        over the segments that do not cross the write pointer (with their ``burn_in`` steps before them).

        :param batch_size: number of segments ``B``
        :param env: VecNormalize to normalise observations and rewards with
        :param n_steps: segment length ``T``
        :param burn_in: number ``L`` of steps before each segment whose observations come with it (recurrent
            policies: the stored state is that of the first burn-in step)
        :return: the segments
        """
        if burn_in < 0 or (burn_in > 0 and self.lstm_states is None):
            raise ValueError(f"burn_in={burn_in} needs a buffer that stores LSTM states and burn_in >= 0")
        if not self.can_sample(n_steps + burn_in):
            raise ValueError(
                f"Cannot sample segments of n_steps={n_steps} (burn_in={burn_in}): only {self.size()} steps per env stored"
            )
        oldest = self.pos if self.full else 0
        window_starts = oldest + np.random.randint(0, self.size() - n_steps - burn_in + 1, size=batch_size)
        starts = (window_starts + burn_in) % self.buffer_size
        env_indices = np.random.randint(0, self.n_envs, size=batch_size)
        return self._get_segments(starts, env_indices, n_steps, env, burn_in)

    def latest(self, n_steps: int, env: VecNormalize | None = None) -> TrajectorySamples:
        """
        The newest ``n_steps`` steps of every env (the on-policy segment), ``B = n_envs``.

        :param n_steps: segment length ``T``
        :param env: VecNormalize to normalise observations and rewards with
        :return: the segments
        """
        if not self.can_sample(n_steps):
            raise ValueError(f"Cannot take the latest n_steps={n_steps}: only {self.size()} steps per env stored")
        starts = np.full(self.n_envs, (self.pos - n_steps) % self.buffer_size)
        return self._get_segments(starts, np.arange(self.n_envs), n_steps, env)

    def _get_segments(  # type: ignore[override]
        self, starts: np.ndarray, env_indices: np.ndarray, n_steps: int, env: VecNormalize | None, burn_in: int = 0
    ) -> TrajectorySamples:
        # (T, 1) + (1, B) -> (T, B) rows of the segment steps
        rows = (starts[None, :] + np.arange(n_steps)[:, None]) % self.buffer_size
        envs = np.broadcast_to(env_indices[None, :], rows.shape)
        last_rows = rows[-1]
        follows_newest = last_rows == self.newest
        n_seg = len(env_indices)
        # the row after each segment's last step; after the newest step (not a row) that step's own row, replaced below
        next_rows = np.where(follows_newest, last_rows, (last_rows + 1) % self.buffer_size)
        truncated = self.truncated[rows, envs]
        trunc_t, trunc_b = np.nonzero(truncated)
        terminal = [self.terminal_observations[(int(rows[t, b]), int(envs[t, b]))] for t, b in zip(trunc_t, trunc_b)]
        # one gather of T * B + B rows: (T, B) -> T * B segment steps, time-major, then the B rows that follow them
        gathered = self._observations_at(
            np.concatenate([rows.reshape(-1), next_rows]), np.concatenate([envs.reshape(-1), env_indices])
        )

        def assemble(obs: np.ndarray, latest: np.ndarray, *terminal_obs: np.ndarray) -> np.ndarray:
            obs[len(obs) - n_seg :][follows_newest] = latest[env_indices[follows_newest]]
            # (T * B + B + K, ...): steps, bootstrap observations, terminal observations of the truncated steps
            return np.concatenate([obs, *(o[None] for o in terminal_obs)], axis=0) if terminal_obs else obs

        observations = _map_obs(assemble, gathered, self.next_observation, *terminal)
        observations = self._normalize_obs(observations, env)  # type: ignore[arg-type]
        # (T, B, 3 + p + d): rewards, terminated, truncated, mu statistics and actions, one host-device copy; the cast to
        # float32 happens once, in the concatenation (integer actions below 2**24 are exact in float32)
        steps = self._as_tensor(
            np.concatenate(
                [
                    self._normalize_reward(self.rewards[rows, envs], env)[..., None],
                    self.terminated[rows, envs][..., None],
                    truncated[..., None],
                    self.behaviour_stats[rows, envs],
                    self.actions[rows, envs].reshape(*rows.shape, -1),
                ],
                axis=-1,
                dtype=np.float32,
            )
        )
        n_behaviour = self.behaviour_dim
        step_actions = steps[..., 3 + n_behaviour :]  # (T, B, d), or (T, B, 1) for discrete actions
        return TrajectorySamples(
            observations=_map_obs(self._as_tensor, observations),
            actions=step_actions.squeeze(-1).long() if self.actions.ndim == 2 else step_actions,
            rewards=steps[..., 0],
            terminated=steps[..., 1],
            truncated=steps[..., 2],
            behaviour_stats=steps[..., 3 : 3 + n_behaviour],
            truncated_index=self._as_tensor(trunc_t * n_seg + trunc_b),
            **self._recurrent_window(starts, env_indices, n_steps, env, burn_in),
        )

    def _recurrent_window(
        self, starts: np.ndarray, env_indices: np.ndarray, n_steps: int, env: VecNormalize | None, burn_in: int
    ) -> dict[str, Any]:
        """The stored states, episode starts and burn-in observations of the segments' windows (recurrent policies)."""
        if self.lstm_states is None:
            return {}
        # (L + T, 1) + (1, B) -> (L + T, B) rows of the window: the burn-in steps, then the segment steps
        rows = (starts[None, :] - burn_in + np.arange(burn_in + n_steps)[:, None]) % self.buffer_size
        envs = np.broadcast_to(env_indices[None, :], rows.shape)
        ended = np.clip(self.terminated[rows, envs] + self.truncated[rows, envs], 0.0, 1.0)
        episode_starts = np.zeros_like(ended)
        episode_starts[1:] = ended[:-1]  # a step after an episode end starts one; the first step's state is stored
        burn_in_obs = None
        if burn_in > 0:  # (L, B) -> L * B rows, time-major
            burn_in_obs = self._normalize_obs(
                self._observations_at(rows[:burn_in].reshape(-1), envs[:burn_in].reshape(-1)), env
            )
            burn_in_obs = _map_obs(self._as_tensor, burn_in_obs)
        return dict(
            lstm_states=self._as_tensor(self.lstm_states[rows[0], env_indices]),
            episode_starts=self._as_tensor(episode_starts),
            burn_in_observations=burn_in_obs,
        )

    def _as_tensor(self, array: np.ndarray) -> th.Tensor:
        """
        A sampled array (a new array, never a view of the storage) as a tensor on the buffer's device: shared on the
        CPU, one copy to another device (SB3's ``to_torch`` copies with ``th.tensor``, ~10x a numpy copy for uint8 images).
        """
        return th.as_tensor(array, device=self.device)


def check_replay_buffer(
    buffer: object, observation_space: spaces.Space, action_space: spaces.Space, n_envs: int, source: str
) -> TrajectoryReplayBuffer:
    """
    Check that a loaded replay buffer fits a model and is whole, before anything samples from it.

    :param buffer: the unpickled object
    :param observation_space: the model's observation space
    :param action_space: the model's action space
    :param n_envs: the model's number of envs
    :param source: where the buffer came from (a file name), for the error message
    :return: the buffer
    :raises ValueError: naming ``source`` and the mismatch
    """
    if not isinstance(buffer, TrajectoryReplayBuffer):
        raise ValueError(f"{source} holds a {type(buffer).__name__}, not an ACER TrajectoryReplayBuffer")
    mismatches = [
        f"{name} {saved} (model: {expected})"
        for name, saved, expected in (
            ("observation space", buffer.observation_space, observation_space),
            ("action space", buffer.action_space, action_space),
            ("n_envs", buffer.n_envs, n_envs),
        )
        if saved != expected
    ]
    if mismatches:
        raise ValueError(f"The replay buffer in {source} does not fit this model: it has {'; '.join(mismatches)}")
    steps = (buffer.buffer_size, buffer.n_envs)
    arrays: dict[str, Any] = {
        "actions": buffer.actions,
        "rewards": buffer.rewards,
        "terminated": buffer.terminated,
        "truncated": buffer.truncated,
        "behaviour_stats": buffer.behaviour_stats,
        **({} if getattr(buffer, "lstm_states", None) is None else {"lstm_states": buffer.lstm_states}),
    }
    damaged = [f"{name} {np.shape(array)}" for name, array in arrays.items() if np.shape(array)[:2] != steps]
    if not 0 <= buffer.pos < buffer.buffer_size:
        damaged.append(f"pos {buffer.pos}")
    if damaged:
        raise ValueError(
            f"The replay buffer in {source} is damaged: expected {steps} (buffer_size, n_envs) steps, got {', '.join(damaged)}"
        )
    return buffer


class DictTrajectoryReplayBuffer(TrajectoryReplayBuffer):
    """
    :class:`TrajectoryReplayBuffer` for ``spaces.Dict`` observations: every key is stored in an
    array of its own (images stay uint8), and the same segments are sampled key by key.
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Space, *args: Any, **kwargs: Any) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(f"DictTrajectoryReplayBuffer needs a Dict observation space, got {observation_space}")
        super().__init__(buffer_size, observation_space, *args, **kwargs)


# ---------------------------------------------------------------------------------------------- choosing the buffer


def select_replay_buffer(
    replay_buffer_class: type[ReplayBuffer] | None,
    replay_buffer_kwargs: dict[str, Any],
    env: VecEnv | None,
    observation_space: spaces.Space,
) -> tuple[type[ReplayBuffer], dict[str, Any]]:
    """
    ACER's replay buffer class and its keyword arguments.

    Without a class: :class:`~sb3_acer.frame_stack.FrameStackTrajectoryReplayBuffer` when ``env`` is wrapped in
    ``VecFrameStack`` (with ``n_stack`` and ``stack_axis`` read from it), else ``DictTrajectoryReplayBuffer`` for Dict
    observations and ``TrajectoryReplayBuffer`` for the others. A ``FrameStackTrajectoryReplayBuffer`` class given
    without ``n_stack`` or ``stack_axis`` gets them from ``env``. The returned keyword arguments are to be saved with
    the model.

    :param replay_buffer_class: the class the user gave, or None (a class that is not a ``TrajectoryReplayBuffer`` is
        returned as it is, for the caller to refuse)
    :param replay_buffer_kwargs: the keyword arguments the user gave (not modified)
    :param env: the algorithm's env (None when loading without one)
    :param observation_space: the algorithm's observation space
    :return: the class and keyword arguments
    """
    # the frame-stack buffer builds on this module's classes, hence the import here rather than at the top
    from sb3_acer.frame_stack import FrameStackTrajectoryReplayBuffer, frame_stack_layout

    kwargs = dict(replay_buffer_kwargs)
    if replay_buffer_class is None:
        layout = frame_stack_layout(env, observation_space)
        if layout is not None:
            return FrameStackTrajectoryReplayBuffer, {**layout, **kwargs}
        dict_obs = isinstance(observation_space, spaces.Dict)
        return (DictTrajectoryReplayBuffer if dict_obs else TrajectoryReplayBuffer), kwargs
    if isinstance(replay_buffer_class, type) and issubclass(replay_buffer_class, FrameStackTrajectoryReplayBuffer):
        if "n_stack" not in kwargs or "stack_axis" not in kwargs:
            layout = frame_stack_layout(env, observation_space)
            if layout is None and "n_stack" not in kwargs:
                raise ValueError(
                    f"{replay_buffer_class.__name__} needs n_stack (and stack_axis) in replay_buffer_kwargs: "
                    "they could not be read from the env (not wrapped in VecFrameStack)"
                )
            kwargs = {**(layout or {}), **kwargs}
    return replay_buffer_class, kwargs

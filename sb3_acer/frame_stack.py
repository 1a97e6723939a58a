"""
Replay of ``VecFrameStack`` observations with one frame per step.

``VecFrameStack(n_stack)`` observations hold the ``n_stack`` newest frames of the episode along one axis
of the observation (first or last, per key for ``spaces.Dict``), oldest first, with zero frames before the
episode's first observation (``StackedObservations`` zero-fills the stack at ``reset()`` and after every
episode end). Storing them whole keeps every frame ``n_stack`` times: Atari's 84x84 frames in stacks of 4
cost 4 x 7056 bytes a step instead of 7056.

:class:`FrameStackTrajectoryReplayBuffer` stores the newest frame of every step once, with the position
of the step in its episode (capped at ``n_stack - 1``, one byte), and rebuilds the stacks at sample time:
the stack of a step is the frames of the ``n_stack`` steps up to it, zero where they precede the
episode's first step. Episode starts are the steps after an episode end (``terminated`` or ``truncated``,
including the ``learn()`` seams closed by ``close_episodes``, where SB3 resets the env).

Write pointer: the ``n_stack - 1`` frames before the oldest row are *kept* (the frame store has
``buffer_size + n_stack - 1`` slots per env, indexed by the step count of the env), so every stored
segment can still be sampled, the oldest row included. The terminal observations of truncated steps
and the observation after the newest step (``n_envs`` of them) stay full stacks.

:func:`frame_stack_layout` reads ``n_stack`` and the stacked axis of an env from its ``VecFrameStack``,
following a ``VecTransposeImage`` applied after it (which moves a last stacked axis first), for
:func:`sb3_acer.buffers.select_replay_buffer`, ACER's choice of buffer class.
"""

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecFrameStack, VecTransposeImage, unwrap_vec_wrapper

from sb3_acer.buffers import Obs, TrajectoryReplayBuffer, _map_obs

StackAxis = str | Mapping[str, str]

_AXES = ("first", "last")


def _stack_frames(axis: str, frames: np.ndarray) -> np.ndarray:
    """
    Concatenate frames along the stacked axis, as ``VecFrameStack`` does.

    :param axis: stacked axis, ``"first"`` or ``"last"``
    :param frames: ``(N, n_stack, *frame_shape)``, oldest frame first
    :return: ``(N, *stacked_shape)``
    """
    n, n_stack, *frame_shape = frames.shape
    if axis == "first":
        # (N, n_stack, c, ...) -> (N, n_stack * c, ...)
        return frames.reshape(n, n_stack * frame_shape[0], *frame_shape[1:])
    # (N, n_stack, ..., c) -> (N, ..., n_stack, c) -> (N, ..., n_stack * c)
    return np.moveaxis(frames, 1, -2).reshape(n, *frame_shape[:-1], n_stack * frame_shape[-1])


class FrameStackTrajectoryReplayBuffer(TrajectoryReplayBuffer):
    """
    :class:`~sb3_acer.buffers.TrajectoryReplayBuffer` for ``VecFrameStack`` observations (``spaces.Box``,
    or ``spaces.Dict`` stacked key by key): stores the newest frame of every step once and rebuilds the
    stacks when sampling (see the module docstring). Samples are the same as the plain buffer's.

    ACER picks it when its env is wrapped in ``VecFrameStack`` and no ``replay_buffer_class`` is given, with
    ``n_stack`` and ``stack_axis`` read from the env (:func:`frame_stack_layout`); passed explicitly as
    ``replay_buffer_class``, the missing ``n_stack`` / ``stack_axis`` are read from the env as well.

    :param buffer_size: Max number of transitions, over all envs
    :param observation_space: Observation space of the stacked observations, as the buffer receives them
    :param action_space: Action space
    :param device: PyTorch device of the sampled tensors
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: Not supported: must be False
    :param handle_timeout_termination: Must be True: truncations are always bootstrapped
    :param behaviour_dim: Number of mu statistics per step; by default derived from the action space
    :param n_stack: Number of frames in a stack (``VecFrameStack``'s ``n_stack``); required
    :param stack_axis: Where the frames are stacked in ``observation_space``, ``"first"`` or ``"last"``
        (after any ``VecTransposeImage``: Atari frames stacked last and transposed are ``"first"``); a mapping
        key -> axis for ``spaces.Dict``, or one axis for every key
    :param check_stacks: On every ``add()``, check that the older frames of the observation's stack are the stored
        frames of the steps before it (zeros after an episode end), so that the rebuilt stack is exactly the
        observation, and raise a ``ValueError`` (storing nothing) if not: the env does not stack frames as
        ``VecFrameStack`` does, ``stack_axis`` is wrong, or the env was reset without ``close_episodes()``.
        Costs one rebuild of ``n_envs`` stacks per step
    :param lstm_state_shape: Shape of the recurrent state stored with every step (LSTM policies), or None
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
        n_stack: int | None = None,
        stack_axis: StackAxis = "last",
        check_stacks: bool = True,
        lstm_state_shape: tuple[int, ...] | None = None,
    ) -> None:
        if n_stack is None or int(n_stack) < 1:
            raise ValueError(f"FrameStackTrajectoryReplayBuffer needs n_stack >= 1 (VecFrameStack's n_stack), got {n_stack}")
        self.n_stack = int(n_stack)
        self.check_stacks = check_stacks
        self.stack_axis: str | dict[str, str] = self._check_layout(observation_space, stack_axis)
        # the steps kept per env: the buffer's rows and the n_stack - 1 steps before the oldest row
        self.frame_slots = max(buffer_size // n_envs, 1) + self.n_stack - 1
        #: steps stored per env since the buffer was created (or reset): the step count of the next step
        self.n_added = 0
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
            behaviour_dim=behaviour_dim,
            lstm_state_shape=lstm_state_shape,
        )

    def _check_layout(self, observation_space: spaces.Space, stack_axis: StackAxis) -> str | dict[str, str]:
        """Validate ``stack_axis`` against the space; returns it as one axis (Box) or one per key (Dict)."""
        if isinstance(observation_space, spaces.Dict):
            subspaces = dict(observation_space.spaces)
            axes = {key: stack_axis[key] if isinstance(stack_axis, Mapping) else stack_axis for key in subspaces}
        elif isinstance(observation_space, spaces.Box):
            if isinstance(stack_axis, Mapping):
                raise ValueError("stack_axis must be 'first' or 'last' for a Box observation space, not a mapping")
            subspaces, axes = {"": observation_space}, {"": stack_axis}
        else:
            raise ValueError(f"FrameStackTrajectoryReplayBuffer needs Box or Dict observations, got {observation_space}")
        for key, space in subspaces.items():
            name = f"observation_space[{key!r}]" if key else "observation_space"
            if not isinstance(space, spaces.Box) or len(space.shape) == 0:
                raise ValueError(f"{name} must be a Box with at least one dimension to hold frame stacks, got {space}")
            if axes[key] not in _AXES:
                raise ValueError(f"stack_axis of {name} must be 'first' or 'last', got {axes[key]!r}")
            size = space.shape[0] if axes[key] == "first" else space.shape[-1]
            if size % self.n_stack != 0:
                raise ValueError(f"{name} {space.shape} does not hold {self.n_stack} frames along its {axes[key]} axis")
        return axes if isinstance(observation_space, spaces.Dict) else axes[""]

    def _frame_shape(self, space: spaces.Space, axis: str) -> tuple[int, ...]:
        shape = list(space.shape or ())
        shape[0 if axis == "first" else -1] //= self.n_stack
        return tuple(shape)

    def _per_key(self, fn: Any, *obs: Any) -> Any:
        """``fn(axis, *arrays)`` on array observations, or key by key (with the key's axis) on dict observations."""
        if isinstance(self.stack_axis, dict):
            return {key: fn(axis, *(o[key] for o in obs)) for key, axis in self.stack_axis.items()}
        return fn(self.stack_axis, *obs)

    # ------------------------------------------------------------------ storage hooks

    def _allocate_observations(self) -> None:
        space = self.observation_space

        def empty(axis: str, sub: spaces.Space) -> np.ndarray:
            return np.zeros((self.frame_slots, self.n_envs, *self._frame_shape(sub, axis)), dtype=sub.dtype)

        #: the newest frame of every step, at slot ``step % frame_slots`` of its env ``(frame_slots, n_envs, *frame)``
        self.frames: Obs = self._per_key(empty, space.spaces if isinstance(space, spaces.Dict) else space)
        #: position of every step in its episode, capped at ``n_stack - 1`` (0: first step after a reset)
        self.episode_step = np.zeros((self.frame_slots, self.n_envs), dtype=np.uint8)

    def _store_observations(self, row: int, obs: Obs) -> None:
        step = self.n_added
        slot = step % self.frame_slots
        # (n_envs, *stacked_shape) -> (n_envs, n_stack, *frame_shape) per key
        frames = self._per_key(self._unstack, self.frames, obs)
        if step == 0:
            # The first step: the older frames of its stack are taken from the stack itself (zeros after a reset), into
            # the slots of steps -(n_stack - 1) .. -1, which are overwritten only once step 0 has left the buffer.
            slots = np.arange(-(self.n_stack - 1), 1) % self.frame_slots  # (n_stack,) steps -(n_stack - 1) .. 0
            self.episode_step[slot] = self.n_stack - 1

            def write(store: np.ndarray, new: np.ndarray) -> None:
                store[slots] = np.swapaxes(new, 0, 1)  # (n_envs, n_stack, *frame) -> (n_stack, n_envs, *frame)

        else:
            newest = self.newest  # the previous step: its flags say whether this step starts an episode
            ended = (self.terminated[newest] + self.truncated[newest]) > 0
            previous = self.episode_step[(step - 1) % self.frame_slots].astype(np.int64)
            position = np.where(ended, 0, np.minimum(previous + 1, self.n_stack - 1))  # (n_envs,)
            if self.check_stacks:
                self._check_continues(step, frames, position)
            self.episode_step[slot] = position

            def write(store: np.ndarray, new: np.ndarray) -> None:
                store[slot] = new[:, -1]

        _map_obs(write, self.frames, frames)

    def _unstack(self, axis: str, store: np.ndarray, value: np.ndarray) -> np.ndarray:
        """
        The frames of stacked observations (the inverse of ``_stack_frames``).

        :param axis: stacked axis, ``"first"`` or ``"last"``
        :param store: the frame store of the key, ``(frame_slots, n_envs, *frame_shape)``
        :param value: stacked observations of the ``n_envs`` envs
        :return: ``(n_envs, n_stack, *frame_shape)``, oldest frame first
        """
        frame_shape = store.shape[2:]
        if axis == "first":
            # (n_envs, n_stack * c, ...) -> (n_envs, n_stack, c, ...)
            return np.asarray(value).reshape(self.n_envs, self.n_stack, *frame_shape)
        # (n_envs, ..., n_stack * c) -> (n_envs, ..., n_stack, c) -> (n_envs, n_stack, ..., c)
        stacked = np.asarray(value).reshape(self.n_envs, *frame_shape[:-1], self.n_stack, frame_shape[-1])
        return np.moveaxis(stacked, -2, 1)

    def _check_continues(self, step: int, frames: Obs, position: np.ndarray) -> None:
        """
        Raise a ``ValueError`` unless the older frames of the new stacks are the stored frames of the steps before
        (zero before the episode's first step), i.e. unless the stacks rebuilt for ``step`` will be the observations.

        :param step: step count of the new step
        :param frames: frames of the new stacks, ``(n_envs, n_stack, *frame_shape)`` per key
        :param position: position of the new step in its episode (capped at ``n_stack - 1``), ``(n_envs,)``
        """

        def continues(store: np.ndarray, new: np.ndarray) -> bool:
            equal_nan = bool(np.issubdtype(new.dtype, np.inexact))
            for j in range(self.n_stack - 1):  # the older frames, oldest first: frame j is `back` steps old
                back = self.n_stack - 1 - j
                older, stored = new[:, j], store[(step - back) % self.frame_slots]  # (n_envs, *frame) views
                within = back <= position  # (n_envs,) the frame is from the same episode
                if within.all():
                    same = np.array_equal(older, stored, equal_nan=equal_nan)
                else:
                    same = np.array_equal(older[within], stored[within], equal_nan=equal_nan) and not older[~within].any()
                if not same:
                    return False
            return True

        result = _map_obs(continues, self.frames, frames)
        if not (all(result.values()) if isinstance(result, dict) else result):
            raise ValueError(
                "FrameStackTrajectoryReplayBuffer: the observation stack does not continue the stored frames "
                f"(n_stack={self.n_stack}, stack_axis={self.stack_axis!r}, step {step}). The env must stack frames "
                "like VecFrameStack (zero-filled at reset, stacked on that axis) and the buffer's close_episodes() "
                "must be called when the env is reset outside of an episode end; otherwise use TrajectoryReplayBuffer."
            )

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
        super().add(obs, next_obs, action, reward, done, infos, behaviour_stats)
        self.n_added += 1

    def _frames_of(self, steps: np.ndarray, envs: np.ndarray) -> Obs:
        """
        The frames of the stacks of stored steps, zero before the episode's first step (VecFrameStack zero-fills at reset).

        :param steps: step counts of the steps (``0`` is the first step stored), ``(N,)``
        :param envs: their envs, ``(N,)``
        :return: ``(N, n_stack, *frame_shape)``, oldest frame first (per key for dict observations)
        """
        back = np.arange(self.n_stack - 1, -1, -1)  # (n_stack,) steps back from each step, oldest frame first
        slots = (steps[:, None] - back[None, :]) % self.frame_slots  # (N, n_stack)
        before_episode = back[None, :] > self.episode_step[steps % self.frame_slots, envs][:, None]  # (N, n_stack)

        def gather(store: np.ndarray) -> np.ndarray:
            frames = store[slots, envs[:, None]]  # (N, n_stack, *frame)
            frames[before_episode] = 0
            return frames

        return _map_obs(gather, self.frames)

    def _observations_at(self, rows: np.ndarray, envs: np.ndarray) -> Obs:
        # the newest row holds step n_added - 1; a row `age` rows older holds step n_added - 1 - age
        steps = self.n_added - 1 - (self.newest - rows) % self.buffer_size
        return self._per_key(_stack_frames, self._frames_of(steps, envs))

    def reset(self) -> None:
        """Empty the buffer. The next step stored is taken with the older frames of its own stack."""
        super().reset()
        self.n_added = 0


# ---------------------------------------------------------------------------------------------- choosing the buffer

#: ``VecTransposeImage`` moves axis ``a`` of an ``(H, W, C)`` observation to ``_TRANSPOSED[a]`` of ``(C, H, W)``
_TRANSPOSED = {0: 1, 1: 2, 2: 0}


def frame_stack_layout(env: VecEnv | None, observation_space: spaces.Space) -> dict[str, Any] | None:
    """
    ``n_stack`` and ``stack_axis`` of :class:`FrameStackTrajectoryReplayBuffer` for the observations of ``env``.

    Reads the outermost ``VecFrameStack`` of ``env`` and follows every ``VecTransposeImage`` applied after it
    (``(H, W, C) -> (C, H, W)``, on the image keys of a Dict), which turns frames stacked last into frames stacked
    first. Other wrappers after the stack must leave the observations' layout alone: the result is checked
    against ``observation_space``.

    :param env: the (wrapped) env of the algorithm
    :param observation_space: the observation space the buffer will receive
    :return: the keyword arguments ``{"n_stack": ..., "stack_axis": ...}``, or None when ``env`` is not wrapped in
        ``VecFrameStack`` or the stacks cannot be rebuilt (a warning says why)
    """
    if env is None:
        return None
    stack_wrapper = unwrap_vec_wrapper(env, VecFrameStack)
    if stack_wrapper is None:
        return None
    stacked = stack_wrapper.stacked_obs
    subs = stacked.sub_stacked_observations if isinstance(stacked.observation_space, spaces.Dict) else {"": stacked}
    # per key: the stacked shape and the index of the stacked axis in it, as the observations leave VecFrameStack
    shapes = {key: tuple(sub.stacked_shape) for key, sub in subs.items()}
    axes = {key: 0 if sub.channels_first else len(shapes[key]) - 1 for key, sub in subs.items()}
    current: VecEnv = env
    while current is not stack_wrapper:
        assert isinstance(current, VecEnvWrapper)
        if isinstance(current, VecTransposeImage) and not current.skip:
            for key in current.image_space_keys if isinstance(current.observation_space, spaces.Dict) else [""]:
                height, width, channels = shapes[key]
                shapes[key] = (channels, height, width)
                axes[key] = _TRANSPOSED[axes[key]]
        current = current.venv
    if isinstance(observation_space, spaces.Dict):
        spaces_by_key = dict(observation_space.spaces)
    else:
        spaces_by_key = {"": observation_space}
    if set(spaces_by_key) != set(shapes) or any(spaces_by_key[key].shape != shapes[key] for key in shapes):
        warnings.warn(
            f"The env is wrapped in VecFrameStack, but its observation space {observation_space} is not the stacked one "
            "(a wrapper after VecFrameStack changes the observations): storing full stacks with TrajectoryReplayBuffer"
        )
        return None
    names = {}
    for key, axis in axes.items():
        ndim = len(shapes[key])
        if axis not in (0, ndim - 1):
            warnings.warn(
                f"The frames of {key or 'the observations'} are stacked along axis {axis} of {shapes[key]} after "
                "VecTransposeImage, neither first nor last: storing full stacks with TrajectoryReplayBuffer"
            )
            return None
        names[key] = "last" if axis == ndim - 1 else "first"
    stack_axis = names if isinstance(observation_space, spaces.Dict) else names[""]
    return {"n_stack": stacked.n_stack, "stack_axis": stack_axis}

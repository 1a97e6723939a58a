"""Helpers shared by the test modules: a fake env whose observations name their step, comparisons, round trips."""

import inspect
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

#: Side of the square frames of :class:`CountingEnv` (``obs="frame"`` and ``"dict"``)
FRAME_SIDE = 36


class CountingEnv(gym.Env):
    """
    A fake env whose every observation names the step it comes from, so that tests read the time order from the data.

    The env counts the steps it ever took (``count``, not reset by ``reset()``) and its episodes. The reward of a step
    is the ``count`` of the observation it was taken in; the observation that follows a step taken in an observation
    of count ``c`` has count ``c + 1``, and so has the next reset observation, which starts ``episode_step`` at 0 and
    the next episode. Observations, by ``obs``:

    - ``"vector"``: ``[count, episode_step, env_id]`` (float32): the observation after ``[c, s, i]`` is
      ``[c + 1, s + 1, i]`` (also the terminal observation of an episode cut after it), the reset one ``[c + 1, 0, i]``;
    - ``"frame"``: a ``(36, 36, 1)`` uint8 frame that changes at every step and never contains a 0 (so that a zero
      frame in a stack is ``VecFrameStack``'s padding); pixels ``(0, 0)``, ``(0, 1)``/``(0, 2)`` and ``(0, 3)`` hold
      the env, the count and the episode (see :func:`frame_name`), which name a frame uniquely;
    - ``"dict"``: ``{"img": frame, "vec": [count, env_id]}``.

    :param env_id: written in the observations
    :param obs: kind of observation
    :param lengths: episode lengths, cycled (episode ``i`` terminates after ``lengths[i % len(lengths)]`` steps);
        None: the episodes never terminate
    :param action_space: Discrete(2) by default; the actions received are kept in ``received_actions``
    """

    def __init__(
        self,
        env_id: int = 0,
        obs: Literal["vector", "frame", "dict"] = "vector",
        lengths: tuple[int, ...] | None = None,
        action_space: spaces.Space | None = None,
    ) -> None:
        frame_space = spaces.Box(0, 255, (FRAME_SIDE, FRAME_SIDE, 1), np.uint8)
        spaces_by_kind: dict[str, spaces.Space] = {
            "vector": spaces.Box(-np.inf, np.inf, (3,), np.float32),
            "frame": frame_space,
            "dict": spaces.Dict({"img": frame_space, "vec": spaces.Box(-np.inf, np.inf, (2,), np.float32)}),
        }
        self.observation_space = spaces_by_kind[obs]
        self.action_space = spaces.Discrete(2) if action_space is None else action_space
        self.env_id, self.obs_kind, self.lengths = env_id, obs, lengths
        self.count, self.episode, self.episode_step = 0, 0, 0
        self.length = None if lengths is None else lengths[0]
        self.received_actions: list[Any] = []

    def _frame(self) -> np.ndarray:
        pixels = np.arange(FRAME_SIDE * FRAME_SIDE) * 7 + self.count * 13 + self.env_id * 101
        frame = (pixels % 250 + 1).astype(np.uint8).reshape(FRAME_SIDE, FRAME_SIDE, 1)
        frame[0, 0, 0] = self.env_id + 1
        frame[0, 1, 0], frame[0, 2, 0] = self.count % 250 + 1, self.count // 250 + 1
        frame[0, 3, 0] = self.episode % 250 + 1
        return frame

    def _obs(self) -> Any:
        if self.obs_kind == "vector":
            return np.array([self.count, self.episode_step, self.env_id], dtype=np.float32)
        if self.obs_kind == "frame":
            return self._frame()
        return {"img": self._frame(), "vec": np.array([self.count, self.env_id], dtype=np.float32)}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        if self.lengths is not None:
            self.length = self.lengths[self.episode % len(self.lengths)]
        self.episode += 1
        self.episode_step = 0
        return self._obs(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self.received_actions.append(np.array(action, copy=True))
        reward = float(self.count)
        self.count += 1
        self.episode_step += 1
        terminated = self.length is not None and self.episode_step >= self.length
        return self._obs(), reward, terminated, False, {}


def frame_name(frame: np.ndarray) -> tuple[int, int, int]:
    """
    ``(env_id, count, episode)`` of a frame of :class:`CountingEnv`.

    :param frame: the frame ``(36, 36)`` or ``(36, 36, 1)``
    :return: its env, count and episode
    """
    pixels = np.asarray(frame).reshape(FRAME_SIDE, FRAME_SIDE).astype(int)
    return pixels[0, 0] - 1, pixels[0, 1] - 1 + 250 * (pixels[0, 2] - 1), pixels[0, 3] - 1


def counting_vec_env(
    n_envs: int = 2,
    obs: Literal["vector", "frame", "dict"] = "vector",
    lengths: Sequence[tuple[int, ...] | None] | None = None,
    time_limits: int | Sequence[int | None] | None = None,
    action_space: spaces.Space | None = None,
) -> DummyVecEnv:
    """
    ``n_envs`` :class:`CountingEnv` (env ``i`` has ``env_id`` ``i``) in a ``DummyVecEnv``.

    :param n_envs: number of envs
    :param obs: kind of observation
    :param lengths: per env, its cycled episode lengths (None: no env terminates)
    :param time_limits: per env, the ``max_episode_steps`` of a ``TimeLimit`` around it, or one for every env (None: none)
    :param action_space: action space of every env
    :return: the vectorized env
    """
    per_env_lengths = [None] * n_envs if lengths is None else list(lengths)
    per_env_limits = [time_limits] * n_envs if time_limits is None or isinstance(time_limits, int) else list(time_limits)
    assert len(per_env_lengths) == len(per_env_limits) == n_envs

    def make(env_id: int) -> gym.Env:
        env: gym.Env = CountingEnv(env_id, obs, per_env_lengths[env_id], action_space)
        limit = per_env_limits[env_id]
        return env if limit is None else TimeLimit(env, max_episode_steps=limit)

    return DummyVecEnv([lambda i=i: make(i) for i in range(n_envs)])


def as_numpy(value: Any) -> Any:
    """Tensors (or dicts of them) as numpy arrays; anything else as it is."""
    if isinstance(value, dict):
        return {key: as_numpy(v) for key, v in value.items()}
    return value.cpu().numpy() if isinstance(value, th.Tensor) else value


def assert_same(a: Any, b: Any, path: str = "buffer") -> None:
    """Equal values of the same types, arrays with the same dtype and shape, recursively."""
    assert type(a) is type(b), path
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        np.testing.assert_array_equal(a, b, err_msg=path)
    elif isinstance(a, dict):
        assert set(a) == set(b), path
        for key in a:
            assert_same(a[key], b[key], f"{path}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    else:
        assert a == b, path


def assert_replay_buffer_round_trip(model: Any, other: Any, path: Path, truncate_last_traj: bool = True) -> Any:
    """
    ``model``'s replay buffer saved to ``path`` and loaded into ``other`` is the same buffer: same class, every
    attribute equal (:func:`assert_same`), and the same segments sampled with the same seed and taken by ``latest``.

    :param model: an ACER model that has filled its replay buffer
    :param other: an ACER model of the same spaces and ``n_envs``
    :param path: the file to save the buffer to
    :param truncate_last_traj: passed to ``other.load_replay_buffer``
    :return: the loaded buffer (``other.replay_buffer``)
    """
    buffer = model.replay_buffer
    model.save_replay_buffer(path)
    other.load_replay_buffer(path, truncate_last_traj=truncate_last_traj)
    loaded = other.replay_buffer
    assert type(loaded) is type(buffer) and loaded is not buffer
    assert set(vars(loaded)) == set(vars(buffer))
    for name, value in vars(buffer).items():
        assert_same(value, getattr(loaded, name), name)
    n_steps = model.n_steps
    batches = []
    for source in (buffer, loaded):
        np.random.seed(5)
        batches.append([*source.sample(4, n_steps=n_steps), *source.latest(n_steps)])
    for x, y in zip(*batches, strict=True):
        assert_same(as_numpy(x), as_numpy(y), "samples")
    return loaded


#: Constructor arguments that say where and how loudly a model runs, not what it learns
NOT_HYPERPARAMETERS = ("self", "policy", "env", "tensorboard_log", "verbose", "device", "_init_setup_model", "kwargs")


def hyperparameters(model: BaseAlgorithm) -> dict[str, Any]:
    """
    What a model learns with, comparable with ``==``: every constructor argument it keeps as an attribute, its class,
    policy class and ``n_envs``. Schedules (any callable that is not a class) become their values at progress 1, 0.5
    and 0; other objects without a value equality (action noise) their ``repr``.

    :param model: an SB3 model, built or loaded
    :return: argument name -> value
    """
    result: dict[str, Any] = {"class": type(model), "policy_class": model.policy_class, "n_envs": model.n_envs}
    result["lr_schedule"] = tuple(float(model.lr_schedule(progress)) for progress in (1.0, 0.5, 0.0))
    for name in inspect.signature(type(model).__init__).parameters:
        if name in NOT_HYPERPARAMETERS or not hasattr(model, name):
            continue
        value = getattr(model, name)
        if callable(value) and not isinstance(value, type):
            value = tuple(float(value(progress)) for progress in (1.0, 0.5, 0.0))
        elif not isinstance(value, (type(None), bool, int, float, str, tuple, list, dict, type)):
            value = repr(value)
        result[name] = value
    return result


def spy_log_ratios(monkeypatch: Any) -> list[Any]:
    """
    Record every log importance ratio ``train()`` computes (``sb3_acer.terms.log_importance_ratio``), in call order.

    :param monkeypatch: pytest's fixture; the spy is removed with it
    :return: the list the log-ratios are appended to
    """
    import sb3_acer.terms as terms_module

    log_ratios: list[Any] = []
    log_importance_ratio = terms_module.log_importance_ratio

    def spy(log_prob: Any, behaviour_log_prob: Any) -> Any:
        out = log_importance_ratio(log_prob, behaviour_log_prob)
        log_ratios.append(out)
        return out

    monkeypatch.setattr(terms_module, "log_importance_ratio", spy)
    return log_ratios

"""
Frame-stack replay: one frame per step, stacks rebuilt at sample time exactly as ``VecFrameStack`` made them.

The envs here are ``helpers.CountingEnv`` with frame observations: 36x36x1 uint8 frames that change on every step
and never contain a 0, so that a zero frame in a stack is ``VecFrameStack``'s padding. Every frame encodes its env,
the ``count`` of steps this env instance ever took and its episode, so the newest frame of a stack names it uniquely;
a ``Recorder`` (the outermost wrapper) keeps every stacked observation the env returned (reset, step and terminal
observations) by that name, and the tests compare what the buffer rebuilds (through ``sample`` and ``latest``) with
it. The reward of a step is the ``count`` of the observation it was taken in, which ties the rebuilt observations to
their steps.
"""

import pickle
from copy import deepcopy
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from helpers import FRAME_SIDE, as_numpy, assert_replay_buffer_round_trip, assert_same, counting_vec_env, frame_name
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    VecEnv,
    VecEnvWrapper,
    VecExtractDictObs,
    VecFrameStack,
    VecTransposeImage,
)

from sb3_acer import ACER, policies
from sb3_acer.buffers import DictTrajectoryReplayBuffer, TrajectoryReplayBuffer, TrajectorySamples
from sb3_acer.frame_stack import FrameStackTrajectoryReplayBuffer, frame_stack_layout

SIDE = FRAME_SIDE
N_STACK = 4
#: episode lengths of the envs (cycled); env 1 is also cut by a TimeLimit of 3 steps
LENGTHS = [(1, 3, 6, 2), (5, 2, 7), (2, 9, 1, 4)]
CNN = dict(net_arch=[16], features_extractor_kwargs=dict(features_dim=16))
MULTI = dict(net_arch=[16], features_extractor_kwargs=dict(cnn_output_dim=8))


def frame_vec_env(dict_obs: bool = False, lengths: list[tuple[int, ...]] = LENGTHS) -> DummyVecEnv:
    """One ``CountingEnv`` of frames per entry of ``lengths``; env 1 is also cut by a TimeLimit of 3 steps."""
    return counting_vec_env(len(lengths), "dict" if dict_obs else "frame", lengths, time_limits=[None, 3, None])


def newest_frame(obs: Any, stack_axis: str) -> np.ndarray:
    """The newest frame ``(36, 36)`` of one stacked image observation."""
    img = obs["img"] if isinstance(obs, dict) else obs
    return img[-1] if stack_axis == "first" else img[..., -1]


def name_of(obs: Any, stack_axis: str) -> tuple[int, int, int]:
    """``(env_id, count, episode)`` of the newest frame of one stacked observation."""
    return frame_name(newest_frame(obs, stack_axis))


def env_row(obs: Any, i: int) -> Any:
    if isinstance(obs, dict):
        return {key: np.array(value[i]) for key, value in obs.items()}
    return np.array(obs[i])


class Recorder(VecEnvWrapper):
    """Keeps every stacked observation the wrapped env returned, by the name of its newest frame."""

    def __init__(self, venv: VecEnv, stack_axis: str) -> None:
        super().__init__(venv)
        self.stack_axis = stack_axis
        self.seen: dict[tuple[int, int, int], Any] = {}

    def _record(self, obs: Any) -> None:
        name = name_of(obs, self.stack_axis)
        assert name not in self.seen, f"{name} returned twice"
        self.seen[name] = deepcopy(obs)

    def reset(self) -> Any:
        obs = self.venv.reset()
        for i in range(self.num_envs):
            self._record(env_row(obs, i))
        return obs

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in range(self.num_envs):
            self._record(env_row(obs, i))
            if dones[i]:
                self._record(infos[i]["terminal_observation"])
        return obs, rewards, dones, infos


def stacked_env(layout: str) -> Recorder:
    """``layout``: "first" (stacked last, then VecTransposeImage), "last" (kept channels-last), "dict"."""
    venv: VecEnv = VecFrameStack(frame_vec_env(dict_obs=layout == "dict"), N_STACK)
    venv = VecTransposeImage(venv, skip=layout == "last")
    return Recorder(venv, "last" if layout == "last" else "first")


def assert_obs_equal(actual: Any, expected: Any) -> None:
    if isinstance(expected, dict):
        assert set(actual) == set(expected)
        for key in expected:
            np.testing.assert_array_equal(actual[key], expected[key], err_msg=key)
    else:
        assert actual.dtype == expected.dtype
        np.testing.assert_array_equal(actual, expected)


def check_rows(obs: Any, recorder: Recorder) -> list[tuple[int, int, int]]:
    """Every row of ``obs`` is an observation the env returned, exactly; returns their names."""
    n_rows = len(obs["img"] if isinstance(obs, dict) else obs)
    names = []
    for i in range(n_rows):
        row = env_row(obs, i)
        name = name_of(row, recorder.stack_axis)
        assert name in recorder.seen, f"row {i}: {name} was never returned by the env"
        assert_obs_equal(row, recorder.seen[name])
        names.append(name)
    return names


def check_batch(batch: TrajectorySamples, recorder: Recorder) -> np.ndarray:
    """
    Segment steps, bootstrap and terminal rows are the env's observations, and belong to their steps.

    :return: ``(env_id, count)`` of the first step of every segment, ``(B, 2)``
    """
    n_steps, n_seg = batch.rewards.shape
    n_rows = n_steps * n_seg
    names = check_rows(as_numpy(batch.observations), recorder)
    env_ids, counts, _ = np.array(names).T
    np.testing.assert_array_equal(counts[:n_rows].reshape(n_steps, n_seg), batch.rewards.numpy())  # step t's obs
    assert (env_ids[:n_rows].reshape(n_steps, n_seg) == env_ids[None, :n_seg]).all()  # one env per segment
    ongoing = (batch.terminated + batch.truncated)[-1].numpy() == 0
    bootstrap = slice(n_rows, n_rows + n_seg)
    np.testing.assert_array_equal(env_ids[bootstrap], env_ids[:n_seg])
    # the observation after the last step is the next frame of its episode (unused where the episode ended)
    np.testing.assert_array_equal(counts[bootstrap][ongoing], counts[n_rows - n_seg : n_rows][ongoing] + 1)
    # terminal observations of truncated steps: the step's next frame, not the reset observation
    np.testing.assert_array_equal(counts[n_rows + n_seg :], counts[batch.truncated_index.numpy()] + 1)
    return np.stack([env_ids[:n_seg], counts[:n_seg]], axis=1)


def check_stored(buffer: TrajectoryReplayBuffer, recorder: Recorder) -> None:
    """Every stored step's rebuilt stack is the observation the env returned for it (``latest`` of every stored step)."""
    first = check_batch(buffer.latest(buffer.size()), recorder)
    np.testing.assert_array_equal(first[:, 0], np.arange(buffer.n_envs))  # segment b: env b


def drive(buffer: TrajectoryReplayBuffer, venv: VecEnv, last_obs: Any, n: int, seed: int = 0) -> Any:
    """``n`` steps of ``venv`` stored like SB3's ``_store_transition`` does (terminal observations into next_obs)."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        actions = rng.integers(0, 2, venv.num_envs)
        new_obs, rewards, dones, infos = venv.step(actions)
        next_obs = deepcopy(new_obs)
        for i in np.nonzero(dones)[0]:
            terminal = infos[i]["terminal_observation"]
            if isinstance(next_obs, dict):
                for key in next_obs:
                    next_obs[key][i] = terminal[key]
            else:
                next_obs[i] = terminal
        behaviour = np.full((venv.num_envs, 2), -np.log(2.0), dtype=np.float32)
        buffer.add(last_obs, next_obs, actions, rewards, dones, infos, behaviour_stats=behaviour)
        last_obs = new_obs
    return last_obs


def make_buffer(venv: VecEnv, rows_per_env: int, **kwargs: Any) -> FrameStackTrajectoryReplayBuffer:
    layout = frame_stack_layout(venv, venv.observation_space)
    assert layout is not None
    return FrameStackTrajectoryReplayBuffer(
        rows_per_env * venv.num_envs,
        venv.observation_space,
        venv.action_space,
        device="cpu",
        n_envs=venv.num_envs,
        **layout,
        **kwargs,
    )


# ---------------------------------------------------------------------------------------------- rebuilt stacks


@pytest.mark.parametrize("layout", ["first", "last", "dict"])
def test_rebuilt_stacks_equal_env_stacks(layout: str) -> None:
    """Episode ends (short episodes, terminations, truncations), a learn()-like seam, and the write pointer."""
    venv = stacked_env(layout)
    expected_axis: Any = {"img": "first", "vec": "last"} if layout == "dict" else layout
    assert frame_stack_layout(venv, venv.observation_space) == {"n_stack": N_STACK, "stack_axis": expected_axis}
    buffer = make_buffer(venv, rows_per_env=11)
    drive(buffer, venv, venv.reset(), 8)
    check_stored(buffer, recorder=venv)
    # a learn() seam: the open episodes are closed, then the env is reset (VecFrameStack zero-fills the stacks)
    buffer.close_episodes()
    drive(buffer, venv, venv.reset(), 30, seed=1)
    assert buffer.full and buffer.pos != 0
    check_stored(buffer, recorder=venv)
    # the stacks of the oldest rows reach back past them (into the frames kept before the oldest row)
    assert (buffer.episode_step[buffer.n_added % buffer.frame_slots] > 0).any()
    assert buffer.truncated.sum() > 0 and buffer.terminated.sum() > 0
    np.random.seed(0)
    for _ in range(10):
        check_batch(buffer.sample(8, n_steps=4), venv)
    check_batch(buffer.latest(4), venv)
    # every valid segment start, the oldest row included, is drawn (and checked) by sample
    stored = buffer.latest(buffer.size())  # the stored steps, oldest first
    starts = {(int(env), int(count)) for env, count in check_batch(buffer.sample(400, n_steps=4), venv)}
    counts = stored.rewards.numpy().astype(int)  # (T, n_envs): the count of every stored step
    assert starts == {(env, int(count)) for env in range(buffer.n_envs) for count in counts[: len(counts) - 3, env]}


def test_frames_before_the_oldest_row_are_kept() -> None:
    """Long episodes in a 5-row buffer: the stacks of the oldest rows hold up to 3 frames of overwritten steps."""
    venv = Recorder(VecFrameStack(frame_vec_env(lengths=[(50,), (50,), (50,)]), N_STACK), "last")
    venv = VecTransposeImage(venv)  # outside the recorder: the recorder sees the stacks channels-last
    buffer = make_buffer(venv, rows_per_env=5)
    assert buffer.stack_axis == "first" and buffer.frame_slots == 5 + 3
    recorder = venv.venv
    assert isinstance(recorder, Recorder)
    obs = venv.reset()
    for n in range(1, 14):
        obs = drive(buffer, venv, obs, 1, seed=n)
        stacks = as_numpy(buffer.latest(buffer.size()).segment_observations)  # every stored step, oldest first
        check_rows(np.moveaxis(stacks, 1, -1), recorder)  # back to channels-last, as recorded
    oldest_stack = stacks[0]  # step 0, env 0
    assert (oldest_stack.reshape(N_STACK, -1) > 0).all()  # 4 real frames, 3 of them from overwritten rows


def test_first_step_taken_mid_episode() -> None:
    """A buffer created mid-episode keeps the older frames of its first stack (no zero-filled assumption)."""
    venv = stacked_env("first")
    obs = venv.reset()
    for _ in range(3):
        obs, *_ = venv.step(np.zeros(3, dtype=np.int64))
    buffer = make_buffer(venv, rows_per_env=6)
    obs = drive(buffer, venv, obs, 9)
    check_stored(buffer, venv)
    buffer.reset()
    assert buffer.n_added == 0 and buffer.size() == 0
    drive(buffer, venv, obs, 4)
    check_stored(buffer, venv)


def test_stacks_that_do_not_continue_are_refused() -> None:
    venv = stacked_env("first")
    buffer = make_buffer(venv, rows_per_env=10)
    obs = drive(buffer, venv, venv.reset(), 3)
    # the env is reset without close_episodes(): the zero-filled stack does not follow the stored frames
    with pytest.raises(ValueError, match="does not continue the stored frames"):
        drive(buffer, venv, venv.reset(), 2)
    assert buffer.n_added == 3
    check_stored(buffer, venv)  # the refused step left the stored steps alone
    # frames stacked along another axis than the one the buffer was told
    wrong = FrameStackTrajectoryReplayBuffer(
        60, venv.observation_space, venv.action_space, device="cpu", n_envs=3, n_stack=2, stack_axis="first"
    )
    with pytest.raises(ValueError, match="does not continue the stored frames"):
        drive(wrong, venv, obs, 3)
    unchecked = FrameStackTrajectoryReplayBuffer(
        60, venv.observation_space, venv.action_space, device="cpu", n_envs=3, n_stack=2, check_stacks=False
    )
    drive(unchecked, venv, venv.reset(), 3)
    with pytest.raises(ValueError, match="n_stack"):
        FrameStackTrajectoryReplayBuffer(60, venv.observation_space, venv.action_space, n_envs=3)
    with pytest.raises(ValueError, match="does not hold 3 frames"):
        FrameStackTrajectoryReplayBuffer(
            60, venv.observation_space, venv.action_space, n_envs=3, n_stack=3, stack_axis="first"
        )


# ---------------------------------------------------------------------------------------------- memory


def array_bytes(value: Any) -> int:
    """nbytes of the arrays in the buffer's attributes (not the sparse dict of terminal observations)."""
    if isinstance(value, np.ndarray):
        return value.nbytes
    if isinstance(value, dict):
        return sum(array_bytes(v) for v in value.values())
    return 0


def bytes_per_step(buffer: TrajectoryReplayBuffer) -> float:
    total = sum(array_bytes(value) for name, value in vars(buffer).items() if name != "terminal_observations")
    return total / (buffer.buffer_size * buffer.n_envs)


@pytest.mark.parametrize(
    "frame_shape, n_actions, n_envs, rows",
    [((1, SIDE, SIDE), 2, 2, 500), ((1, 84, 84), 6, 16, 1000)],  # a test frame; Atari's (capacity 16k)
)
def test_bytes_per_step(frame_shape: tuple[int, ...], n_actions: int, n_envs: int, rows: int) -> None:
    stacked = spaces.Box(0, 255, (N_STACK * frame_shape[0], *frame_shape[1:]), np.uint8)
    buffer = FrameStackTrajectoryReplayBuffer(
        rows * n_envs, stacked, spaces.Discrete(n_actions), device="cpu", n_envs=n_envs, n_stack=N_STACK, stack_axis="first"
    )
    frame_bytes = int(np.prod(frame_shape))
    mu_bytes = 4 * n_actions
    per_step = bytes_per_step(buffer)
    assert per_step <= 1.1 * frame_bytes + mu_bytes, per_step
    # against the plain buffer, which stores the 4 frames of every stack
    if frame_bytes < 2000:
        plain = TrajectoryReplayBuffer(rows * n_envs, stacked, spaces.Discrete(n_actions), device="cpu", n_envs=n_envs)
        assert bytes_per_step(plain) > N_STACK * frame_bytes


# ---------------------------------------------------------------------------------------------- through ACER


def spy_batches(model: ACER) -> list[TrajectorySamples]:
    """
    Keep every batch ACER trains on (what the buffer's ``sample`` and ``latest`` return), and compare it with the same
    segments of a plain ``TrajectoryReplayBuffer`` fed the same steps (full stacks), sampled with the same random
    state: every field is equal.
    """
    buffer = model.replay_buffer
    twin = TrajectoryReplayBuffer(
        buffer.buffer_size * buffer.n_envs, buffer.observation_space, buffer.action_space, device="cpu", n_envs=buffer.n_envs
    )
    batches: list[TrajectorySamples] = []

    def both(name: str) -> Any:
        method, twin_method = getattr(buffer, name), getattr(twin, name)

        def call(*args: Any, **kwargs: Any) -> Any:
            state = np.random.get_state()
            result = method(*args, **kwargs)
            after = np.random.get_state()
            np.random.set_state(state)
            plain = twin_method(*args, **kwargs)
            np.random.set_state(after)
            if isinstance(result, TrajectorySamples):
                for field, value, plain_value in zip(result._fields, result, plain, strict=True):
                    assert_same(as_numpy(value), as_numpy(plain_value), field)
                batches.append(result)
            return result

        return call

    for name in ("record_behaviour", "add", "close_episodes", "sample", "latest"):
        setattr(buffer, name, both(name))
    return batches


@pytest.mark.parametrize("layout", ["first", "dict"])
def test_acer_trains_on_the_env_stacks(layout: str) -> None:
    """
    Every batch ACER trains on, across episode ends, a learn() seam and buffer wrap-around, holds the env's stacks,
    and equals the plain buffer's.
    """
    venv = stacked_env(layout)
    policy, policy_kwargs = ("MultiInputPolicy", MULTI) if layout == "dict" else ("CnnPolicy", CNN)
    model = ACER(
        policy,
        venv,
        n_steps=4,
        buffer_size=3 * 14,
        batch_size=6,
        replay_ratio=2.0,
        replay_start=0,
        policy_kwargs=policy_kwargs,
        seed=0,
    )
    buffer = model.replay_buffer
    assert type(buffer) is FrameStackTrajectoryReplayBuffer
    assert model.replay_buffer_kwargs["n_stack"] == N_STACK
    batches = spy_batches(model)
    model.learn(36)
    model.learn(60)  # reset_num_timesteps=True: SB3 resets the env, the buffer closes the open episodes
    assert buffer.full and model.replay_buffer is buffer
    assert len(batches) == model._n_updates > 15
    for batch in batches:
        check_batch(batch, venv)
    check_stored(buffer, venv)
    assert any(batch.truncated.sum() > 0 for batch in batches) and any(batch.terminated.sum() > 0 for batch in batches)


def test_acer_picks_the_buffer_automatically() -> None:
    # SB3 adds VecTransposeImage after the stack: (36, 36, 4) -> (4, 36, 36), stacked first
    model = ACER("CnnPolicy", VecFrameStack(frame_vec_env(), N_STACK), n_steps=4, buffer_size=300, policy_kwargs=CNN)
    assert isinstance(model.env, VecTransposeImage)
    assert type(model.replay_buffer) is FrameStackTrajectoryReplayBuffer
    assert model.replay_buffer.stack_axis == "first" and model.replay_buffer.n_stack == N_STACK
    model.learn(40)  # every add checks the stack it was given against the rebuilt one
    # channels-last frames kept channels-last; vector observations (stacked on the last axis)
    mlp = ACER("MlpPolicy", VecTransposeImage(VecFrameStack(frame_vec_env(), 2), skip=True), buffer_size=300)
    assert isinstance(mlp.replay_buffer, FrameStackTrajectoryReplayBuffer)
    assert (mlp.replay_buffer.n_stack, mlp.replay_buffer.stack_axis) == (2, "last")
    cartpole = ACER("MlpPolicy", VecFrameStack(DummyVecEnv([lambda: gym.make("CartPole-v1")]), 3), buffer_size=300)
    assert isinstance(cartpole.replay_buffer, FrameStackTrajectoryReplayBuffer)
    assert cartpole.replay_buffer.frames.shape == (300 + 2, 1, 4)  # type: ignore[union-attr]
    cartpole.learn(30)
    # without VecFrameStack: the plain buffers
    assert type(ACER("CnnPolicy", frame_vec_env(), buffer_size=300).replay_buffer) is TrajectoryReplayBuffer
    multi = ACER("MultiInputPolicy", frame_vec_env(dict_obs=True), buffer_size=300, policy_kwargs=MULTI)
    assert type(multi.replay_buffer) is DictTrajectoryReplayBuffer
    # a wrapper after the stack that changes the observations: full stacks, with a warning
    with pytest.warns(UserWarning, match="not the stacked one"):
        extracted = VecExtractDictObs(VecFrameStack(frame_vec_env(dict_obs=True), N_STACK), "vec")
        assert type(ACER("MlpPolicy", extracted, buffer_size=300).replay_buffer) is TrajectoryReplayBuffer


def test_acer_explicit_buffer_class(tmp_path: Path) -> None:
    env = VecFrameStack(frame_vec_env(), N_STACK)
    # the class alone: n_stack and stack_axis are read from the env
    model = ACER("CnnPolicy", env, buffer_size=300, policy_kwargs=CNN, replay_buffer_class=FrameStackTrajectoryReplayBuffer)
    assert (model.replay_buffer.n_stack, model.replay_buffer.stack_axis) == (N_STACK, "first")  # type: ignore[attr-defined]
    # the plain buffer on request
    plain = ACER("CnnPolicy", env, buffer_size=300, policy_kwargs=CNN, replay_buffer_class=TrajectoryReplayBuffer)
    assert type(plain.replay_buffer) is TrajectoryReplayBuffer
    with pytest.raises(ValueError, match="needs n_stack"):
        ACER("CnnPolicy", frame_vec_env(), policy_kwargs=CNN, replay_buffer_class=FrameStackTrajectoryReplayBuffer)
    # the buffer's class and arguments are saved with the model
    model.save(tmp_path / "model")
    loaded = ACER.load(tmp_path / "model", env=env)
    assert type(loaded.replay_buffer) is FrameStackTrajectoryReplayBuffer
    assert loaded.replay_buffer_kwargs == {"n_stack": N_STACK, "stack_axis": "first"}


@pytest.mark.parametrize("layout", ["first", "dict"])
def test_save_load_replay_buffer_round_trip(tmp_path: Path, layout: str) -> None:
    venv = stacked_env(layout)
    policy, policy_kwargs = ("MultiInputPolicy", MULTI) if layout == "dict" else ("CnnPolicy", CNN)
    kwargs: dict[str, Any] = dict(n_steps=4, buffer_size=3 * 9, replay_start=0, policy_kwargs=policy_kwargs)
    model = ACER(policy, venv, seed=0, **kwargs)
    model.learn(48)
    buffer = model.replay_buffer
    assert buffer.full and len(buffer.terminal_observations) > 0
    other = ACER(policy, venv, seed=1, **kwargs)
    loaded = assert_replay_buffer_round_trip(model, other, tmp_path / "buffer.pkl")
    assert type(loaded) is FrameStackTrajectoryReplayBuffer
    check_stored(loaded, venv)
    # and it goes on being filled: the env is reset by learn(), the seam closed, the stacks still check out
    other.learn(12, reset_num_timesteps=False)
    assert loaded is other.replay_buffer and loaded.n_added == buffer.n_added + 4
    check_stored(loaded, venv)
    assert pickle.loads(pickle.dumps(loaded)).n_added == loaded.n_added


@pytest.mark.parametrize("layout", ["first", "dict"])
def test_one_preprocessing_for_both_networks(layout: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """
    ``batch_statistics_and_average`` (what ``train()`` calls) gives what the online and the average networks give
    on the batch each on their own, and converts the images to float once, not once per network.
    """
    policy, policy_kwargs = ("MultiInputPolicy", MULTI) if layout == "dict" else ("CnnPolicy", CNN)
    model = ACER(policy, stacked_env(layout), n_steps=4, buffer_size=60, batch_size=3, policy_kwargs=policy_kwargs, seed=0)
    model.learn(40)
    th.nn.init.normal_(model.policy.action_net.weight)  # the average network now differs from the online one
    batch = model.replay_buffer.sample(3, n_steps=4)
    with th.no_grad():
        stats_all, latent_all = model.policy.batch_statistics(batch)
        average_stats = model.policy.batch_average_statistics(batch)
    assert not th.allclose(stats_all[: batch.n_rows], average_stats)
    calls = []
    original = policies.preprocess_obs

    def counting(obs, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(obs)
        return original(obs, *args, **kwargs)

    monkeypatch.setattr(policies, "preprocess_obs", counting)
    with th.no_grad():
        got = model.policy.batch_statistics_and_average(batch)
    for value, expected in zip(got, (stats_all, latent_all, average_stats), strict=True):
        th.testing.assert_close(value, expected, rtol=0, atol=0)
    assert len(calls) == 1
    if layout == "dict":
        assert calls[0] is batch.observations
    else:  # CnnPolicy: the same images, in channels-last memory order
        assert th.equal(calls[0], batch.observations) and calls[0].is_contiguous(memory_format=th.channels_last)

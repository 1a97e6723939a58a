"""Recurrent ACER: states stored with the steps, replayed from, burnt in, reset at episode starts; predict with state."""

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit
from helpers import spy_log_ratios
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import FakeImageEnv, SimpleMultiObsEnv
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

from sb3_acer import ACER
from sb3_acer.buffers import TrajectoryReplayBuffer, TrajectorySamples
from sb3_acer.recurrent import ACERLstmPolicy, unroll

LSTM = dict(net_arch=[16], lstm_hidden_size=8)
FAST = dict(n_steps=5, buffer_size=1000, batch_size=4, replay_ratio=1.0, replay_start=40, policy_kwargs=LSTM)


class MemoryEnv(gym.Env):
    """The first observation shows a sign; later ones show 0; the last step rewards acting on the sign (needs memory)."""

    def __init__(self, continuous: bool = False, length: int = 4) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32) if continuous else spaces.Discrete(2)
        self.length, self.t, self.sign = length, 0, 1.0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t, self.sign = 0, float(self.np_random.choice([-1.0, 1.0]))
        return np.array([self.sign, 1.0], dtype=np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        value = float(np.ravel(action)[0]) if isinstance(self.action_space, spaces.Box) else 2.0 * float(action) - 1.0
        terminated = self.t >= self.length
        reward = float(value * self.sign) if terminated else 0.0
        return np.array([0.0, 0.0], dtype=np.float32), reward, terminated, False, {}


def memory_env(n_envs: int = 2, continuous: bool = False, time_limit: int | None = None) -> DummyVecEnv:
    def make() -> gym.Env:
        env: gym.Env = MemoryEnv(continuous)
        return env if time_limit is None else TimeLimit(env, max_episode_steps=time_limit)

    return DummyVecEnv([make for _ in range(n_envs)])


def record_acting_states(model: ACER, monkeypatch: pytest.MonkeyPatch) -> list[np.ndarray]:
    """Spy on acting: the state every step was acted from, ``(n_envs, 2, n_layers, H)`` per step."""
    states: list[np.ndarray] = []
    act = model.policy.act_recurrent

    def spy(*args: Any, **kwargs: Any) -> Any:
        out = act(*args, **kwargs)
        states.append(ACERLstmPolicy.state_to_stored(out[2]).cpu().numpy())
        return out

    monkeypatch.setattr(model.policy, "act_recurrent", spy)
    return states


@pytest.mark.parametrize("continuous", [False, True])
def test_stored_states_are_the_acting_states(continuous: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every stored step keeps the state it was acted from (zero at episode starts), and a sampled segment starts there."""
    model = ACER("MlpLstmPolicy", memory_env(continuous=continuous, time_limit=3), seed=0, **FAST)
    acting = record_acting_states(model, monkeypatch)
    model.learn(60)
    buffer = model.replay_buffer
    assert buffer.lstm_states is not None and buffer.lstm_states.shape == (500, 2, 2, 1, 8)
    np.testing.assert_array_equal(buffer.lstm_states[:30], np.stack(acting))
    # at each episode start the state was reset: the step after an episode end (and the very first) acted from zero
    ended = (buffer.terminated[:29] + buffer.truncated[:29]) > 0
    assert ended.any() and (buffer.lstm_states[1:30][ended] == 0).all() and (buffer.lstm_states[0] == 0).all()
    assert (np.abs(buffer.lstm_states[1:30][~ended]) > 0).any(axis=(1, 2, 3)).all()
    np.random.seed(3)
    batch = buffer.sample(6, n_steps=5)
    np.random.seed(3)
    starts = np.random.randint(0, 30 - 5 + 1, size=6)
    env_indices = np.random.randint(0, 2, size=6)
    assert batch.lstm_states is not None
    np.testing.assert_array_equal(batch.lstm_states.numpy(), np.stack(acting)[starts, env_indices])


def test_episode_starts_inside_a_segment_reset_the_state() -> None:
    """Rows after an episode start inside a segment do not depend on the stored state; rows before it do."""
    model = ACER("MlpLstmPolicy", memory_env(time_limit=3), seed=0, **FAST)
    model.learn(60)
    batch = model.replay_buffer.sample(8, n_steps=5)
    assert batch.episode_starts is not None and batch.lstm_states is not None
    ended = th.clamp(batch.terminated + batch.truncated, max=1.0)
    np.testing.assert_array_equal(batch.episode_starts[1:].numpy(), ended[:-1].numpy())
    assert (batch.episode_starts[0] == 0).all()
    other = batch._replace(lstm_states=batch.lstm_states + 0.5)
    with th.no_grad():
        stats, _ = model.policy.batch_statistics(batch)
        stats_other, _ = model.policy.batch_statistics(other)
    n_steps, n_seg = batch.rewards.shape
    seg, seg_other = stats[: n_steps * n_seg].view(n_steps, n_seg, -1), stats_other[: n_steps * n_seg].view(n_steps, n_seg, -1)
    after_start = th.cumsum(batch.episode_starts, dim=0) > 0  # (T, B): at or after the first episode start
    assert after_start.any() and (~after_start).any()
    th.testing.assert_close(seg[after_start], seg_other[after_start], rtol=0, atol=0)
    assert not th.allclose(seg[~after_start], seg_other[~after_start])


def test_burn_in_changes_only_the_starting_state() -> None:
    """
    A segment with L burn-in steps gives what the segment alone gives from the state the burn-in unrolls to; with the
    policy that acted, that state is the stored one of the segment's first step.
    """
    frozen = {**FAST, "replay_ratio": 0.0, "learning_rate": 0.0}  # the online network stays the one that acted
    model = ACER("MlpLstmPolicy", memory_env(time_limit=7), seed=0, lstm_burn_in=3, **frozen)
    model.learn(80)
    buffer = model.replay_buffer
    np.random.seed(0)
    burnt = buffer.sample(6, n_steps=5, burn_in=3)
    np.random.seed(0)
    window_starts = np.random.randint(0, 40 - 8 + 1, size=6)
    env_indices = np.random.randint(0, 2, size=6)
    plain = buffer._get_segments((window_starts + 3) % buffer.buffer_size, env_indices, 5, None)
    assert burnt.burn_in_observations is not None and plain.lstm_states is not None and burnt.episode_starts is not None
    policy = model.policy
    with th.no_grad():
        state = policy._window_start_state(policy.lstm, policy.features_extractor, burnt)
    # the burn-in reproduces the acting states (the policy did not change since it acted), reset where the segment's
    # first step starts an episode
    keep = (1.0 - burnt.episode_starts[3]).view(-1, 1, 1, 1)  # (B,) -> (B, 1, 1, 1)
    assert (keep == 0).any() and (keep == 1).any()
    th.testing.assert_close(policy.state_to_stored(state) * keep, plain.lstm_states, rtol=1e-5, atol=1e-6)
    # and the segment rows are those of the plain segment started from the burnt-in state
    with th.no_grad():
        stats_burnt, _ = policy.batch_statistics(burnt)
        stats_plain, _ = policy.batch_statistics(plain._replace(lstm_states=policy.state_to_stored(state) * keep))
    th.testing.assert_close(stats_burnt, stats_plain, rtol=1e-6, atol=1e-6)


def test_average_network_unrolls_its_own_state(monkeypatch: pytest.MonkeyPatch) -> None:
    """
    The KL target phi_avg comes from the average LSTM, burnt in and unrolled with its own weights from the stored state
    (step by step here, resetting at episode starts), not from the online LSTM's states.
    """
    model = ACER("MlpLstmPolicy", memory_env(time_limit=3), seed=0, lstm_burn_in=2, **FAST)
    model.learn(60)
    policy = model.policy
    with th.no_grad():
        for param in policy.lstm.parameters():  # the online LSTM moves away from the average one
            param.add_(0.3)
    batch = model.replay_buffer.sample(6, n_steps=5, burn_in=2)
    average = policy.average_policy
    assert batch.lstm_states is not None and batch.episode_starts is not None and batch.burn_in_observations is not None
    starts = batch.episode_starts  # (2 + 5, 6)
    with th.no_grad():
        got = policy.batch_average_statistics(batch)
        burn_in = policy.extract_features(batch.burn_in_observations, average.features_extractor).view(2, 6, -1)
        segment = policy.extract_features(batch.segment_observations, average.features_extractor).view(5, 6, -1)
        features = th.cat([burn_in, segment])  # (7, 6, F)
        state = (batch.lstm_states.permute(1, 2, 0, 3)[0], batch.lstm_states.permute(1, 2, 0, 3)[1])
        rows = []
        for t in range(7):  # step by step, resetting where an episode starts
            keep = (1.0 - starts[t]).view(1, -1, 1)
            out, state = average.lstm(features[t : t + 1], (state[0] * keep, state[1] * keep))
            if t >= 2:
                rows.append(average.action_net(average.policy_net(out[0])))
        expected = th.cat(rows)
        online_outputs, _, _ = unroll(policy.lstm, features, starts, policy.stored_to_state(batch.lstm_states))
        with_online_state = average.action_net(average.policy_net(online_outputs[2:].reshape(30, -1)))
    th.testing.assert_close(got, expected, rtol=1e-5, atol=1e-6)
    assert not th.allclose(got, with_online_state, atol=1e-4)


@pytest.mark.parametrize("continuous", [False, True])
def test_on_policy_update_has_ratio_one(continuous: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """The on-policy segment starts from the exact acting states: log rho = 0 on every row (up to float rounding)."""
    model = ACER("MlpLstmPolicy", memory_env(continuous=continuous, time_limit=3), seed=0, lstm_burn_in=2, **FAST)
    log_ratios = spy_log_ratios(monkeypatch)
    latest = model.replay_buffer.latest
    first_of_train: list[int] = []

    def spy_latest(n_steps: int, env: Any = None) -> TrajectorySamples:
        first_of_train.append(len(log_ratios))
        return latest(n_steps, env)

    monkeypatch.setattr(model.replay_buffer, "latest", spy_latest)
    model.learn(100)
    assert len(first_of_train) == 10
    for index in first_of_train:
        assert float(log_ratios[index].abs().max()) <= 1e-6, log_ratios[index]
    assert max(float(r.abs().max()) for r in log_ratios) > 1e-3  # the replayed segments are off-policy


def test_predict_with_state_and_episode_start() -> None:
    """RecurrentPPO's predict: state in and out, reset where episode_start is 1; evaluate_policy runs on it."""
    model = ACER("MlpLstmPolicy", memory_env(), seed=0, **FAST)
    model.learn(40)
    env = memory_env()
    obs = env.reset()
    actions, state = model.predict(obs, deterministic=True)
    assert actions.shape == (2,) and state is not None and state[0].shape == (1, 2, 8) and state[1].shape == (1, 2, 8)
    zeros = model.predict(np.zeros((2, 2), dtype=np.float32), state=state, episode_start=np.ones(2), deterministic=True)
    fresh = model.predict(np.zeros((2, 2), dtype=np.float32), deterministic=True)
    np.testing.assert_array_equal(zeros[1][0], fresh[1][0])  # episode_start resets the state
    carried = model.predict(np.zeros((2, 2), dtype=np.float32), state=state, episode_start=np.zeros(2), deterministic=True)
    assert not np.allclose(carried[1][0], fresh[1][0])  # and without it the state is carried
    single, single_state = model.predict(obs[0], deterministic=True)  # one unbatched observation
    assert np.shape(single) == () and single_state is not None and single_state[0].shape == (1, 1, 8)
    mean, _ = evaluate_policy(model, env, n_eval_episodes=4)
    assert np.isfinite(mean)


def test_save_load_keeps_policy_and_buffer_states(tmp_path: Path) -> None:
    model = ACER("MlpLstmPolicy", memory_env(continuous=True), seed=0, lstm_burn_in=2, **FAST)
    model.learn(60)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    loaded = ACER.load(tmp_path / "model", env=memory_env(continuous=True))
    assert isinstance(loaded.policy, ACERLstmPolicy) and loaded.lstm_burn_in == 2 and loaded.policy.lstm_hidden_size == 8
    obs = np.array([[1.0, 1.0], [-1.0, 1.0]], dtype=np.float32)
    state = (np.full((1, 2, 8), 0.1, dtype=np.float32), np.full((1, 2, 8), -0.2, dtype=np.float32))
    for a, b in zip(model.predict(obs, state, deterministic=True), loaded.predict(obs, state, deterministic=True)):
        np.testing.assert_allclose(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64), rtol=0, atol=0)
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    assert loaded.replay_buffer.lstm_states is not None
    np.testing.assert_array_equal(loaded.replay_buffer.lstm_states, model.replay_buffer.lstm_states)
    loaded.learn(30, reset_num_timesteps=False)


@pytest.mark.parametrize(
    "make_env, policy",
    [
        (lambda: VecNormalize(memory_env(continuous=True)), "MlpLstmPolicy"),
        (lambda: DummyVecEnv([lambda: TimeLimit(SimpleMultiObsEnv(), max_episode_steps=6)] * 2), "MultiInputLstmPolicy"),
        (
            lambda: VecFrameStack(
                DummyVecEnv([lambda: TimeLimit(FakeImageEnv(screen_height=36, screen_width=36), 8)] * 2), n_stack=2
            ),
            "CnnLstmPolicy",
        ),
    ],
    ids=["vec-normalize", "dict-obs", "frame-stack-images"],
)
def test_lstm_policies_with_wrappers_and_spaces(make_env: Any, policy: str) -> None:
    env = make_env()
    kwargs = dict(LSTM, features_extractor_kwargs=dict(features_dim=16) if policy == "CnnLstmPolicy" else {})
    if policy == "MultiInputLstmPolicy":
        kwargs["features_extractor_kwargs"] = dict(cnn_output_dim=8)
    model = ACER(policy, env, seed=0, lstm_burn_in=2, **{**FAST, "policy_kwargs": kwargs, "buffer_size": 400})
    model.learn(60)
    assert model._n_updates > 6 and model.replay_buffer.lstm_states is not None
    if policy == "CnnLstmPolicy":
        assert type(model.replay_buffer).__name__ == "FrameStackTrajectoryReplayBuffer"
    actions, state = model.predict(env.reset(), deterministic=True)
    assert len(actions) == 2 and state is not None


class NoStateBuffer(TrajectoryReplayBuffer):
    def __init__(self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Space, device: Any = "auto",
                 n_envs: int = 1, optimize_memory_usage: bool = False) -> None:  # fmt: skip
        super().__init__(buffer_size, observation_space, action_space, device, n_envs, optimize_memory_usage)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(policy="MlpLstmPolicy", lstm_burn_in=-1), "lstm_burn_in"),
        (dict(policy="MlpPolicy", lstm_burn_in=2), "lstm_burn_in"),
        (dict(policy="MlpLstmPolicy", replay_buffer_class=NoStateBuffer), "NoStateBuffer"),
        (dict(policy="MlpLstmPolicy", policy_kwargs=dict(lstm_hidden_size=0)), "lstm_hidden_size"),
    ],
)
def test_bad_recurrent_arguments_raise(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        ACER(env=make_vec_env("CartPole-v1"), **kwargs)

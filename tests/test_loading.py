"""
Loading models and replay buffers (overrides at load time, open episodes, files that do not fit or are damaged),
and env data that is not finite.
"""

import pickle
import warnings
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan

from sb3_acer import ACER
from sb3_acer.buffers import TrajectorySamples

TINY = dict(net_arch=[16])
FAST = dict(n_steps=5, buffer_size=400, batch_size=4, replay_ratio=1.0, replay_start=20, policy_kwargs=TINY)


def _count_latest(model: ACER, monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Spy on the on-policy segments ``train()`` takes: the ``n_steps`` of each ``latest()`` call."""
    calls: list[int] = []
    latest = model.replay_buffer.latest

    def spy(n_steps: int, env: Any = None) -> TrajectorySamples:
        calls.append(n_steps)
        return latest(n_steps, env)

    monkeypatch.setattr(model.replay_buffer, "latest", spy)
    return calls


def test_trust_region_space_survives_save_and_load(tmp_path: Path) -> None:
    """A model saved with the projection on probabilities trains with it after loading; a load-time override applies."""
    model = ACER("MlpPolicy", "CartPole-v1", trust_region_space="probabilities", seed=0, **FAST)
    model.learn(40)
    model.save(tmp_path / "model.zip")
    loaded = ACER.load(tmp_path / "model.zip", env=make_vec_env("CartPole-v1"))
    assert loaded.trust_region_space == "probabilities"
    overridden = ACER.load(tmp_path / "model.zip", env=make_vec_env("CartPole-v1"), trust_region_space="statistics")
    assert overridden.trust_region_space == "statistics"
    # which projection runs: spies on the two, one update each
    for model, expected in ((loaded, "probabilities"), (overridden, "statistics")):
        calls: list[str] = []
        for name in ("statistics", "probabilities"):
            method = getattr(model, f"_project_{name}")
            setattr(
                model,
                f"_project_{name}",
                lambda *args, name=name, method=method, calls=calls: calls.append(name) or method(*args),
            )
        model.learn(10)
        assert calls == [expected] * 2  # one on-policy update per 5 steps, no replay before replay_start
    with pytest.raises(ValueError, match="trust_region_space"):
        ACER.load(tmp_path / "model.zip", trust_region_space="kl")


@pytest.mark.parametrize("new_n_steps", [3, 10])
def test_load_with_n_steps_override_trains_every_segment(
    tmp_path: Path, new_n_steps: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``ACER.load(path, n_steps=k)``: one on-policy update per k steps, each on the k newest steps (train_freq follows)."""
    model = ACER("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2, seed=0), seed=0, **FAST)
    model.learn(50)
    model.save(tmp_path / "model")
    loaded = ACER.load(tmp_path / "model", env=make_vec_env("CartPole-v1", n_envs=2, seed=1), n_steps=new_n_steps)
    assert loaded.n_steps == new_n_steps and loaded.train_freq.frequency == new_n_steps
    calls = _count_latest(loaded, monkeypatch)
    steps_per_env = 6 * new_n_steps
    loaded.learn(2 * steps_per_env)  # 2 envs
    assert calls == [new_n_steps] * 6


def test_load_overrides_of_buffer_size_replay_start_and_sdn_samples(tmp_path: Path) -> None:
    model = ACER("MlpPolicy", "Pendulum-v1", seed=0, **FAST)
    model.learn(30)
    model.save(tmp_path / "model")
    overrides = dict(buffer_size=50, replay_start=0, n_sdn_samples=2)
    loaded = ACER.load(tmp_path / "model", env=make_vec_env("Pendulum-v1", n_envs=1), **overrides)
    assert loaded.replay_buffer.buffer_size == 50 and loaded.replay_start == 0 and loaded.n_sdn_samples == 2
    loaded.learn(60)  # wraps around the smaller buffer and replays from the first train() on
    assert loaded.replay_buffer.full and loaded._n_updates > 60 // 5


@pytest.mark.parametrize(
    "override, name",
    [
        (dict(n_steps=0), "n_steps"),
        (dict(buffer_size=3), "buffer_size"),
        (dict(n_sdn_samples=0), "n_sdn_samples"),
        (dict(n_correction_samples=0), "n_correction_samples"),
    ],
)
def test_bad_load_overrides_raise(tmp_path: Path, override: dict[str, Any], name: str) -> None:
    model = ACER("MlpPolicy", "Pendulum-v1", seed=0, **FAST)
    model.save(tmp_path / "model")
    with pytest.raises(ValueError, match=name):
        ACER.load(tmp_path / "model", env=make_vec_env("Pendulum-v1", n_envs=1), **override)


def _trained(tmp_path: Path, env_id: str = "CartPole-v1", n_envs: int = 2) -> tuple[ACER, Path]:
    model = ACER("MlpPolicy", make_vec_env(env_id, n_envs=n_envs, seed=0), seed=0, **FAST)
    model.learn(60)
    path = tmp_path / "buffer.pkl"
    model.save_replay_buffer(path)
    return model, path


def test_load_replay_buffer_closes_open_episodes(tmp_path: Path) -> None:
    """The loaded buffer's newest step of every env ends its episode: the next stored step is not its successor."""
    model, path = _trained(tmp_path)
    saved = model.replay_buffer
    row = saved.newest
    open_envs = np.flatnonzero((saved.terminated[row] + saved.truncated[row]) == 0)
    assert len(open_envs) > 0
    other = ACER("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2, seed=1), seed=1, **FAST)
    other.load_replay_buffer(path)
    loaded = other.replay_buffer
    np.testing.assert_array_equal(loaded.truncated[row, open_envs], 1.0)
    for env_idx in open_envs:  # bootstrapped from the observation that followed the newest step
        np.testing.assert_array_equal(loaded.terminal_observations[(row, int(env_idx))], saved.next_observation[env_idx])
    other.learn(20, reset_num_timesteps=False)
    np.testing.assert_array_equal(loaded.truncated[row, open_envs], 1.0)  # still an episode end after more steps
    # False keeps them open, as saved
    kept = ACER("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2, seed=1), seed=1, **FAST)
    kept.load_replay_buffer(path, truncate_last_traj=False)
    np.testing.assert_array_equal(kept.replay_buffer.truncated[row], saved.truncated[row])


@pytest.mark.parametrize(
    "env_id, n_envs, mismatch",
    [("Acrobot-v1", 2, "observation space"), ("CartPole-v1", 3, "n_envs"), ("Pendulum-v1", 2, "observation space")],
)
def test_load_replay_buffer_of_another_model_raises(tmp_path: Path, env_id: str, n_envs: int, mismatch: str) -> None:
    _, path = _trained(tmp_path)
    other = ACER("MlpPolicy", make_vec_env(env_id, n_envs=n_envs), seed=0, **FAST)
    with pytest.raises(ValueError, match=mismatch) as info:
        other.load_replay_buffer(path)
    assert "buffer.pkl" in str(info.value)


def test_load_damaged_replay_buffer_raises(tmp_path: Path) -> None:
    _, path = _trained(tmp_path)
    model = ACER("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2), seed=0, **FAST)
    data = path.read_bytes()
    truncated = tmp_path / "truncated.pkl"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"truncated\.pkl"):
        model.load_replay_buffer(truncated)
    garbage = tmp_path / "garbage.pkl"
    garbage.write_bytes(b"not a pickle at all" * 10)
    with pytest.raises(ValueError, match=r"garbage\.pkl"):
        model.load_replay_buffer(garbage)
    other = tmp_path / "other.pkl"
    other.write_bytes(pickle.dumps({"not": "a buffer"}))
    with pytest.raises(ValueError, match="dict"):
        model.load_replay_buffer(other)
    # a buffer whose arrays were cut: refused, not sampled from
    buffer = pickle.loads(data)
    buffer.rewards = buffer.rewards[:10]
    cut = tmp_path / "cut.pkl"
    cut.write_bytes(pickle.dumps(buffer))
    with pytest.raises(ValueError, match=r"damaged.*rewards"):
        model.load_replay_buffer(cut)


def test_replay_buffer_extend_is_refused(tmp_path: Path) -> None:
    model, _ = _trained(tmp_path)
    with pytest.raises(NotImplementedError, match="behaviour_stats"):
        model.replay_buffer.extend(None, None, None, None, None, [{}])


class NonFiniteEnv(gym.Env):
    """Finite steps, then a NaN or inf in the observation or the reward at step ``at`` of env ``bad_env`` only."""

    def __init__(self, env_idx: int, bad_env: int, at: int, what: str) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Discrete(2)
        self.env_idx, self.bad_env, self.at, self.what, self.t = env_idx, bad_env, at, what, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        bad = self.env_idx == self.bad_env and self.t == self.at
        obs = np.array([self.t, np.nan if bad and self.what == "observation" else 0.0], dtype=np.float32)
        reward = np.inf if bad and self.what == "reward" else 1.0
        return obs, reward, False, False, {}


@pytest.mark.parametrize("what", ["observation", "reward"])
@pytest.mark.parametrize("check_nan", [False, True])
def test_non_finite_env_data_is_refused_where_it_enters(what: str, check_nan: bool) -> None:
    """A NaN / inf from env 1 at step 13: a ValueError naming env 1 and the quantity, and nothing of that step stored."""
    venv: Any = DummyVecEnv([lambda i=i: NonFiniteEnv(i, bad_env=1, at=13, what=what) for i in range(2)])
    if check_nan:
        venv = VecCheckNan(venv, raise_exception=False, warn_once=True)  # warns, then ACER refuses the step
    model = ACER("MlpPolicy", venv, seed=0, **{**FAST, "replay_start": 1000})
    with pytest.raises(ValueError, match=f"non-finite {'next observation' if what == 'observation' else what} from env 1"):
        model.learn(100)
    buffer = model.replay_buffer
    assert buffer.size() == 12  # steps 1..12 stored, step 13 not
    assert np.isfinite(buffer.rewards).all() and np.isfinite(buffer.next_observation).all()


def test_load_damaged_model_zip_raises_naming_the_file(tmp_path: Path) -> None:
    model = ACER("MlpPolicy", "CartPole-v1", seed=0, **FAST)
    model.save(tmp_path / "model.zip")
    data = (tmp_path / "model.zip").read_bytes()
    (tmp_path / "cut.zip").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.zip"):
        ACER.load(tmp_path / "cut.zip")
    # a byte flipped inside the stored policy weights: the zip's CRC check fails
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        info = archive.getinfo("policy.pth")
        offset = info.header_offset + 30 + len(info.filename) + len(info.extra) + info.compress_size // 2
    corrupted = bytearray(data)
    corrupted[offset] ^= 0xFF
    (tmp_path / "flipped.zip").write_bytes(bytes(corrupted))
    with pytest.raises(ValueError, match=r"flipped\.zip"):
        ACER.load(tmp_path / "flipped.zip")
    loaded = ACER.load(tmp_path / "model.zip")  # the intact file still loads
    assert loaded.n_steps == model.n_steps


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v1"])
def test_no_warning_from_sb3_setup(env_id: str, tmp_path: Path) -> None:
    """ACER's n_steps is not SB3's n-step horizon: building, saving and loading a model warns about nothing."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = ACER("MlpPolicy", env_id, seed=0, n_steps=20, buffer_size=400, policy_kwargs=TINY)
        model.save(tmp_path / "model")
        loaded = ACER.load(tmp_path / "model", env=make_vec_env(env_id, n_envs=1))
    assert type(loaded.replay_buffer).__name__ == "TrajectoryReplayBuffer" and loaded.train_freq.frequency == 20


def test_acer_docstring_example_runs() -> None:
    """The example in ``ACER``'s docstring runs as a doctest and gives what it shows."""
    import doctest

    import sb3_acer.acer

    result = doctest.testmod(sb3_acer.acer, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 5 and result.failed == 0, result

"""ACER behaves like any Stable-Baselines3 algorithm: saving, callbacks, logging, wrappers, seeding, policies, spaces."""

import re
from collections import defaultdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import FakeImageEnv, IdentityEnvMultiBinary, IdentityEnvMultiDiscrete, SimpleMultiObsEnv
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecNormalize

import sb3_acer
from sb3_acer import ACER
from sb3_acer.acer import DIAGNOSTICS
from sb3_acer.buffers import DictTrajectoryReplayBuffer

TINY = dict(net_arch=[16])
FAST = dict(n_steps=5, buffer_size=400, batch_size=4, replay_ratio=2.0, replay_start=20, policy_kwargs=TINY)
ENV_IDS = ["CartPole-v1", "Pendulum-v1"]

#: every ACER argument that save/load must keep, with non-default values
ACER_ARGS = dict(
    n_steps=5,
    replay_ratio=1.5,
    replay_start=15,
    truncation_clip=5.0,
    trust_region=False,  # non-default, so that a lost value is seen
    trust_region_delta=0.5,
    average_decay=0.9,
    q_coef=0.3,
    ent_coef=0.02,
    n_sdn_samples=3,
    n_correction_samples=2,
    batch_size=4,
    buffer_size=300,
    gamma=0.95,
    learning_rate=2e-3,
    max_grad_norm=5.0,
)


class RecordingLogger(Logger):
    """A logger that keeps every recorded value (SB3's keeps the last one until the next dump)."""

    def __init__(self) -> None:
        super().__init__(folder=None, output_formats=[])
        self.records: dict[str, list[Any]] = defaultdict(list)

    def record(self, key: str, value: Any, exclude: str | tuple[str, ...] | None = None) -> None:
        self.records[key].append(value)
        super().record(key, value, exclude)


def assert_state_dicts_equal(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        th.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)


def assert_optimizer_states_equal(a: th.optim.Optimizer, b: th.optim.Optimizer) -> None:
    state_a, state_b = a.state_dict(), b.state_dict()
    assert state_a["param_groups"] == state_b["param_groups"]
    assert state_a["state"].keys() == state_b["state"].keys() and len(state_a["state"]) > 0
    for index, values in state_a["state"].items():
        assert values.keys() == state_b["state"][index].keys()
        for name, value in values.items():
            th.testing.assert_close(value, state_b["state"][index][name], rtol=0, atol=0)


# ---------------------------------------------------------------------------------------------- saving


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_save_load_identical(tmp_path: Path, env_id: str) -> None:
    model = ACER("MlpPolicy", env_id, policy_kwargs=TINY, seed=0, **ACER_ARGS)
    model.learn(150)
    path = tmp_path / "acer.zip"
    model.save(path)
    loaded = ACER.load(path, device="cpu")

    state = model.policy.state_dict()
    assert any(key.startswith("average_policy.") for key in state)
    # the average network has diverged from the online one, so comparing it is meaningful
    assert not th.equal(state["average_policy.action_net.weight"], state["action_net.weight"])
    assert_state_dicts_equal(state, loaded.policy.state_dict())
    assert_optimizer_states_equal(model.policy.optimizer, loaded.policy.optimizer)
    for name, value in ACER_ARGS.items():
        assert getattr(loaded, name) == value, name
    assert loaded.num_timesteps == model.num_timesteps and loaded._n_updates == model._n_updates

    obs = np.array([model.observation_space.sample() for _ in range(20)])
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])

    # resume with an env: training goes on from where it stopped
    resumed = ACER.load(path, env=make_vec_env(env_id, n_envs=2, seed=1))
    n_updates = resumed._n_updates
    resumed.learn(100, reset_num_timesteps=False)
    assert resumed.num_timesteps == model.num_timesteps + 100
    assert resumed._n_updates > n_updates
    assert resumed.replay_buffer.n_envs == 2 and resumed.replay_buffer.size() == 50
    assert not th.equal(resumed.policy.state_dict()["action_net.weight"], state["action_net.weight"])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_average_policy_is_polyak_average(env_id: str) -> None:
    model = ACER("MlpPolicy", env_id, seed=0, **FAST)
    model.learn(60)
    state = {key: value.clone() for key, value in model.policy.state_dict().items()}
    pairs = [(key, key.replace("average_policy.", "").replace("policy_net.", "mlp_extractor.policy_net.", 1)) for key in state]
    pairs = [(avg, online) for avg, online in pairs if avg.startswith("average_policy.")]
    assert {online for _, online in pairs} >= {"action_net.weight", "action_net.bias"}
    if env_id == "Pendulum-v1":
        assert ("average_policy.log_std", "log_std") in pairs
    model.policy.update_average(0.25)
    new = model.policy.state_dict()
    for avg, online in pairs:
        th.testing.assert_close(new[avg], 0.25 * state[avg] + 0.75 * state[online], msg=avg)


def test_average_update_after_load_and_set_parameters(tmp_path: Path) -> None:
    """The average update keeps reaching the average network of a loaded model and after set_parameters / .to()."""
    model = ACER("MlpPolicy", "CartPole-v1", seed=0, **FAST)
    model.learn(60)
    model.save(tmp_path / "model")
    loaded = ACER.load(tmp_path / "model", device="cpu")
    other = ACER("MlpPolicy", "CartPole-v1", seed=1, **FAST)
    other.set_parameters(model.get_parameters())
    other.policy.to("cpu")
    for policy in (loaded.policy, other.policy):
        before = policy.average_policy.action_net.weight.detach().clone()
        online = policy.action_net.weight.detach().clone()
        policy.update_average(0.25)
        th.testing.assert_close(policy.average_policy.action_net.weight, 0.25 * before + 0.75 * online)


# ---------------------------------------------------------------------------------------------- env handling


def test_set_env() -> None:
    model = ACER("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2, seed=0), seed=0, **FAST)
    model.learn(40)
    buffer = model.replay_buffer
    model.set_env(make_vec_env("CartPole-v1", n_envs=2, seed=1))
    model.learn(40, reset_num_timesteps=False)
    assert model.num_timesteps == 80 and model.replay_buffer is buffer and buffer.size() == 40
    # the env was reset by set_env: the episodes in the buffer were cut
    assert ((buffer.truncated[19] + buffer.terminated[19]) > 0).all()
    with pytest.raises(ValueError):
        model.set_env(make_vec_env("MountainCar-v0", n_envs=2))


class CountingCallback(BaseCallback):
    def __init__(self, stop_at: int | None = None) -> None:
        super().__init__()
        self.stop_at = stop_at
        self.counts: dict[str, int] = defaultdict(int)

    def _on_training_start(self) -> None:
        self.counts["training_start"] += 1

    def _on_rollout_start(self) -> None:
        self.counts["rollout_start"] += 1

    def _on_rollout_end(self) -> None:
        self.counts["rollout_end"] += 1

    def _on_training_end(self) -> None:
        self.counts["training_end"] += 1

    def _on_step(self) -> bool:
        self.counts["step"] += 1
        return self.stop_at is None or self.n_calls < self.stop_at


def test_callback_counts() -> None:
    model = ACER("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2, seed=0), seed=0, **FAST)
    callback = CountingCallback()
    model.learn(60, callback=callback)
    assert dict(callback.counts) == dict(training_start=1, rollout_start=6, rollout_end=6, step=30, training_end=1)


def test_callback_stops_training() -> None:
    model = ACER("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2, seed=0), seed=0, **FAST)
    callback = CountingCallback(stop_at=12)
    model.learn(1000, callback=callback)
    assert callback.counts["step"] == 12 and model.num_timesteps == 24
    buffer = model.replay_buffer
    assert buffer.size() == 11  # the step the callback stopped at was not stored
    assert model._n_updates >= 2
    model.learn(20, reset_num_timesteps=False)
    assert model.num_timesteps == 44 and buffer.size() == 21
    # the env was reset: the stored episodes were cut at the newest step stored before the stop
    for env_idx in range(2):
        assert buffer.truncated[10, env_idx] or buffer.terminated[10, env_idx]


def test_checkpoint_and_eval_callbacks(tmp_path: Path) -> None:
    model = ACER("MlpPolicy", "CartPole-v1", seed=0, **FAST)
    checkpoint = CheckpointCallback(save_freq=50, save_path=str(tmp_path / "ckpt"), name_prefix="acer")
    evaluation = EvalCallback(
        make_vec_env("CartPole-v1", n_envs=1, seed=5),
        eval_freq=50,
        n_eval_episodes=2,
        log_path=str(tmp_path / "eval"),
        best_model_save_path=str(tmp_path / "best"),
    )
    model.learn(150, callback=CallbackList([checkpoint, evaluation]))
    saved = sorted(p.name for p in (tmp_path / "ckpt").iterdir())
    assert saved == ["acer_100_steps.zip", "acer_150_steps.zip", "acer_50_steps.zip"]
    ACER.load(tmp_path / "ckpt" / "acer_100_steps.zip").predict(np.zeros(4, np.float32))
    results = np.load(tmp_path / "eval" / "evaluations.npz")
    np.testing.assert_array_equal(results["timesteps"], [50, 100, 150])
    assert (tmp_path / "best" / "best_model.zip").exists()


def test_progress_bar() -> None:
    model = ACER("MlpPolicy", "CartPole-v1", seed=0, **FAST)
    model.learn(50, progress_bar=True)
    assert model.num_timesteps == 50


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_tensorboard(tmp_path: Path, env_id: str) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = ACER("MlpPolicy", env_id, tensorboard_log=str(tmp_path), seed=0, **dict(FAST, replay_start=0))
    model.learn(400 if env_id == "Pendulum-v1" else 200, log_interval=1)
    assert [p.name for p in tmp_path.iterdir()] == ["ACER_1"]
    events = EventAccumulator(str(tmp_path / "ACER_1"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    expected = {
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
    }
    assert {f"train/{name}" for name in expected} <= tags, sorted(tags)
    assert {f"train/{name}" for name in DIAGNOSTICS} <= tags
    for tag in expected:
        assert all(np.isfinite(event.value) for event in events.Scalars(f"train/{tag}"))
    model.learn(50)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ACER_1", "ACER_2"]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vec_normalize(env_id: str) -> None:
    venv = VecNormalize(make_vec_env(env_id, n_envs=2, seed=0), gamma=0.99)
    model = ACER("MlpPolicy", venv, seed=0, **FAST)
    model.learn(150)
    buffer = model.replay_buffer
    # the buffer holds the original observations ...
    ended = (buffer.terminated[buffer.newest] + buffer.truncated[buffer.newest]) > 0
    assert not ended.all()
    np.testing.assert_allclose(buffer.next_observation[~ended], venv.get_original_obs()[~ended])
    # ... and samples them normalised with the current statistics
    np.random.seed(1)
    normalised = buffer.sample(4, env=venv, n_steps=5)
    np.random.seed(1)
    raw = buffer.sample(4, n_steps=5)
    assert not th.allclose(normalised.observations, raw.observations)
    np.testing.assert_allclose(
        normalised.observations.numpy(), venv.normalize_obs(raw.observations.numpy()), rtol=1e-5, atol=1e-5
    )
    np.testing.assert_allclose(normalised.rewards.numpy(), venv.normalize_reward(raw.rewards.numpy()), rtol=1e-5, atol=1e-5)
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_seeded_runs_identical(env_id: str) -> None:
    def run(seed: int) -> ACER:
        return ACER("MlpPolicy", make_vec_env(env_id, n_envs=2), seed=seed, **dict(FAST, replay_start=0)).learn(100)

    first, second, other = run(3), run(3), run(4)
    assert first._n_updates == second._n_updates and first._n_updates > 10
    assert_state_dicts_equal(first.policy.state_dict(), second.policy.state_dict())
    np.testing.assert_array_equal(first.replay_buffer.actions, second.replay_buffer.actions)
    assert not th.equal(first.policy.state_dict()["action_net.weight"], other.policy.state_dict()["action_net.weight"])


# ---------------------------------------------------------------------------------------------- policies and n_envs


@pytest.mark.parametrize("discrete, n_envs", [(True, 1), (False, 4)])
def test_cnn_policy(discrete: bool, n_envs: int) -> None:
    env = make_vec_env(lambda: FakeImageEnv(screen_height=36, screen_width=36, n_channels=1, discrete=discrete), n_envs=n_envs)
    policy_kwargs = dict(TINY, features_extractor_kwargs=dict(features_dim=16))
    model = ACER(
        "CnnPolicy", env, n_steps=4, buffer_size=40 * n_envs, batch_size=2, replay_start=0, policy_kwargs=policy_kwargs, seed=0
    )
    model.learn(16 * n_envs)
    buffer = model.replay_buffer
    assert buffer.observations.dtype == np.uint8 and buffer.observations.shape == (40, n_envs, 1, 36, 36)
    assert model._n_updates > 4
    obs = env.reset()
    action, _ = model.predict(obs)
    assert action.shape == (n_envs, *env.action_space.shape) and all(env.action_space.contains(a) for a in action)


@pytest.mark.parametrize("discrete, n_envs", [(True, 1), (False, 4)])
def test_multi_input_policy(discrete: bool, n_envs: int) -> None:
    env = make_vec_env(lambda: SimpleMultiObsEnv(discrete_actions=discrete), n_envs=n_envs)
    policy_kwargs = dict(TINY, features_extractor_kwargs=dict(cnn_output_dim=8))
    model = ACER(
        "MultiInputPolicy",
        env,
        n_steps=4,
        buffer_size=40 * n_envs,
        batch_size=2,
        replay_start=0,
        policy_kwargs=policy_kwargs,
        seed=0,
    )
    model.learn(16 * n_envs)
    assert isinstance(model.replay_buffer, DictTrajectoryReplayBuffer)
    assert model._n_updates > 4
    obs = env.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (n_envs, *env.action_space.shape) and all(env.action_space.contains(a) for a in action)


def test_policies_exported_at_top_level() -> None:
    # every policy name ACER accepts is importable from the package, as the class the name stands for
    assert set(ACER.policy_aliases) <= set(sb3_acer.__all__)
    for name, policy_class in ACER.policy_aliases.items():
        assert getattr(sb3_acer, name) is policy_class
    model = ACER(sb3_acer.MlpLstmPolicy, "CartPole-v1", **dict(FAST, policy_kwargs=dict(TINY, lstm_hidden_size=8)))
    assert type(model.policy) is ACER.policy_aliases["MlpLstmPolicy"]


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("n_envs", [1, 4])
def test_n_envs(env_id: str, n_envs: int) -> None:
    model = ACER("MlpPolicy", make_vec_env(env_id, n_envs=n_envs, seed=0), seed=0, **dict(FAST, replay_start=0))
    model.learn(40 * n_envs)
    assert model.n_envs == model.replay_buffer.n_envs == n_envs
    assert model.num_timesteps == 40 * n_envs and model.replay_buffer.size() == 40
    assert model._n_updates > 8  # 8 on-policy updates and some replayed ones
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_on_policy_and_no_trust_region(env_id: str) -> None:
    def run(**kwargs: Any) -> tuple[ACER, RecordingLogger]:
        model = ACER("MlpPolicy", env_id, seed=0, **dict(FAST, replay_start=0, **kwargs))
        logger = RecordingLogger()
        model.set_logger(logger)
        model.learn(60)
        return model, logger

    on_policy, _ = run(replay_ratio=0.0)
    assert on_policy._n_updates == 12  # one update per n_steps: no replay
    replayed, _ = run(replay_ratio=3.0)
    assert replayed._n_updates > 12
    _, logger = run(trust_region=False)
    assert len(logger.records["train/trust_region_adjustment"]) == 12
    assert all(value == 0.0 for value in logger.records["train/trust_region_adjustment"])
    assert all(value == 0.0 for value in logger.records["train/trust_region_active"])
    model, logger = run(trust_region=True, trust_region_delta=1e-8)
    assert max(logger.records["train/trust_region_adjustment"]) > 0.0
    assert max(logger.records["train/trust_region_active"]) > 0.0
    # switched off on the built model: the next updates are not projected
    model.trust_region = False
    model.learn(20, reset_num_timesteps=False)
    assert logger.records["train/trust_region_active"][-4:] == [0.0] * 4


# ---------------------------------------------------------------------------------------------- Box actions


class MatrixActionEnv(gym.Env):
    """Box observations, matrix-shaped Box actions with asymmetric bounds; checks every action it gets."""

    low = np.array([[-1.0, 0.0], [2.0, -5.0]])
    high = np.array([[1.0, 3.0], [4.0, 5.0]])

    def __init__(self, dtype: type = np.float64) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.action_space = spaces.Box(self.low.astype(dtype), self.high.astype(dtype), dtype=dtype)
        self.t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self.observation_space.sample(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        assert action.shape == (2, 2) and action.dtype == self.action_space.dtype, (action.shape, action.dtype)
        assert self.action_space.contains(action), action
        self.t += 1
        target = 0.5 * (self.low + self.high)
        return self.observation_space.sample(), float(-np.square(action - target).sum()), False, self.t >= 10, {}


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_matrix_box_actions(dtype: type) -> None:
    env = make_vec_env(lambda: MatrixActionEnv(dtype), n_envs=2, seed=0)
    model = ACER("MlpPolicy", env, seed=0, **dict(FAST, replay_start=0, policy_kwargs=dict(TINY, log_std_init=1.0)))
    model.learn(100)
    buffer = model.replay_buffer
    assert buffer.actions.shape == (200, 2, 4) and buffer.behaviour_stats.shape == (200, 2, 8)
    assert np.abs(buffer.actions[:50]).max() > 1.0  # raw samples are stored, only the env gets clipped actions

    obs = np.array([env.observation_space.sample() for _ in range(16)])
    action, _ = model.predict(obs, deterministic=True)
    assert action.dtype == dtype and action.shape == (16, 2, 2)
    assert (action >= MatrixActionEnv.low).all() and (action <= MatrixActionEnv.high).all()
    single, _ = model.predict(obs[0])
    assert single.dtype == dtype and single.shape == (2, 2) and env.action_space.contains(single)
    # deterministic actions are the Gaussian mean, clipped to [-1, 1] and rescaled to the bounds
    with th.no_grad():
        stats = model.policy.statistics(th.as_tensor(obs))[0]
        mean = model.policy.distribution.mean_log_std(stats)[0].numpy().reshape(16, 2, 2)
    expected = MatrixActionEnv.low + 0.5 * (np.clip(mean, -1.0, 1.0) + 1.0) * (MatrixActionEnv.high - MatrixActionEnv.low)
    np.testing.assert_allclose(action, expected, rtol=1e-5, atol=1e-5)
    stochastic, _ = model.predict(np.repeat(obs[:1], 200, axis=0))
    assert stochastic.dtype == dtype and env.action_space.contains(stochastic[0])
    assert (stochastic == MatrixActionEnv.low).any() and (stochastic == MatrixActionEnv.high).any()  # clipped, not squashed


# ---------------------------------------------------------------------------------------------- errors


@pytest.mark.parametrize("env", [IdentityEnvMultiDiscrete(dim=2), IdentityEnvMultiBinary(dim=2)])
def test_unsupported_action_spaces(env: gym.Env) -> None:
    name = type(env.action_space).__name__
    with pytest.raises(ValueError, match=name):
        ACER("MlpPolicy", env)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(n_steps=0), "n_steps"),
        (dict(n_steps=2.5), "n_steps"),
        (dict(replay_ratio=-1.0), "replay_ratio"),
        (dict(truncation_clip=-0.5), "truncation_clip"),
        (dict(trust_region_delta=0.0), "trust_region_delta"),
        (dict(trust_region_delta=-1.0), "trust_region_delta"),
        (dict(action_noise=NormalActionNoise(np.zeros(1), np.ones(1))), "action_noise"),
        (dict(trust_region_space="logit"), "trust_region_space"),
        (dict(trust_region_space="probabilities"), "trust_region_space"),  # on Box actions
        (dict(n_correction_samples=0), "n_correction_samples"),
        (dict(n_correction_samples=2.0), "n_correction_samples"),
    ],
)
def test_bad_arguments(kwargs: dict[str, Any], name: str) -> None:
    value = next(iter(kwargs.values()))
    on_box = name == "action_noise" or kwargs.get("trust_region_space") == "probabilities"
    env_id = "Pendulum-v1" if on_box else "CartPole-v1"
    with pytest.raises(ValueError, match=re.escape(name)) as error:
        ACER("MlpPolicy", env_id, **kwargs)
    assert repr(value) in str(error.value) or str(value) in str(error.value)


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_loss_stops_training(env_id: str, value: float) -> None:
    model = ACER("MlpPolicy", env_id, seed=0, **dict(FAST, replay_start=0))
    model.learn(25)
    n_updates = model._n_updates
    assert n_updates >= 4  # the first updates, on finite rewards, went through
    # a non-finite reward that got into the replay by another route than the env (the env's are refused at add())
    model.replay_buffer.rewards[model.replay_buffer.newest] = value
    with pytest.raises(ValueError, match="non-finite") as error:
        model.train(gradient_steps=1, batch_size=model.batch_size)
    assert re.search(r"q_loss|q_ret", str(error.value)), str(error.value)
    assert all(th.isfinite(p).all() for p in model.policy.parameters())  # includes the average network
    for state in model.policy.optimizer.state.values():
        assert all(th.isfinite(v).all() for v in state.values())

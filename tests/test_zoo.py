"""RL Zoo integration: the real entry points (scripts/train.py, scripts/enjoy.py), the YAML, tuning."""

import argparse
import contextlib
import importlib.util
import os
import pickle
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rl_zoo3")  # the zoo extra: pip install -e ".[zoo]"
pytest.importorskip("optuna")

import gymnasium as gym
import numpy as np
import optuna
import yaml
from helpers import hyperparameters
from stable_baselines3.common.env_util import make_vec_env

from sb3_acer import ACER
from sb3_acer.zoo import (
    ALGO_NAME,
    DEFAULT_CONFIG_FILE,
    N_ENVS_CHOICES,
    RL_ZOO3_CHECKED_VERSION,
    EvaluationACER,
    acer_experiment_manager_class,
    convert_acer_params,
    evaluation_buffer_size,
    experiment_manager,
    register_acer,
    rl_zoo3_assumptions_broken,
    sample_acer_params,
    zoo_enjoy,
    zoo_train,
)
from sb3_acer.zoo.cli import _import_env_packages, _zoo_args

ROOT = Path(__file__).resolve().parent.parent
TRAIN = ROOT / "scripts" / "train.py"
ENJOY = ROOT / "scripts" / "enjoy.py"
CONFIG = ROOT / "hyperparams" / "acer.yml"
LSTM_CONFIG = ROOT / "hyperparams" / "acer_lstm.yml"
ATARI100K_CONFIG = ROOT / "hyperparams" / "acer_atari100k.yml"
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
# Fast CartPole settings on top of the YAML entry
FAST = ["-params", "replay_start:200", "buffer_size:4000"]

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _run(script: Path, *args: str, cwd: Path, timeout: float = 120) -> str:
    """Run a script as a user does (another process, another folder); return its output."""
    result = subprocess.run(
        [sys.executable, str(script), *args],
        cwd=cwd,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-5000:]
    return output


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Log folder of a 2000-step zoo run of ACER on CartPole-v1, with its replay buffer saved."""
    logs = tmp_path_factory.mktemp("logs")
    output = _run(
        TRAIN,
        *("--env", "CartPole-v1", "-n", "2000", "-f", str(logs), "--seed", "1"),
        *("--eval-freq", "1000", "--eval-episodes", "2", "--save-replay-buffer", *FAST),
        cwd=tmp_path_factory.mktemp("cwd"),
    )
    assert f"Loading hyperparameters from: {CONFIG}" in output
    return logs


# ---------------------------------------------------------------------------------- registration


def test_import_sb3_acer_does_not_need_rl_zoo3() -> None:
    code = "import sys, sb3_acer, sb3_acer.zoo; assert not any(m.split('.')[0] in ('rl_zoo3', 'optuna') for m in sys.modules)"
    subprocess.run([sys.executable, "-c", code], check=True, env=ENV, timeout=60)


def test_package_entry_point_and_default_config_file(tmp_path: Path) -> None:
    """``python -m sb3_acer.zoo`` runs the package's entry point; the default hyperparameters are the repository's."""
    import sb3_acer.zoo

    assert DEFAULT_CONFIG_FILE == CONFIG and DEFAULT_CONFIG_FILE.is_file()
    assert all(hasattr(sb3_acer.zoo, name) for name in sb3_acer.zoo.__all__)
    result = subprocess.run([sys.executable, "-m", "sb3_acer.zoo"], cwd=tmp_path, env=ENV, capture_output=True, text=True)
    assert result.returncode == 2 and "usage: python -m sb3_acer.zoo {train,enjoy}" in result.stderr


def test_register_acer_is_idempotent() -> None:
    """register_acer fills rl-zoo3's registries and touches nothing else of rl-zoo3."""
    import rl_zoo3
    import rl_zoo3.exp_manager
    import rl_zoo3.train
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    register_acer()
    algos = dict(rl_zoo3.ALGOS)
    register_acer()
    assert dict(rl_zoo3.ALGOS) == algos
    assert rl_zoo3.ALGOS[ALGO_NAME] is ACER and rl_zoo3.exp_manager.ALGOS[ALGO_NAME] is ACER
    assert HYPERPARAMS_SAMPLER[ALGO_NAME] is sample_acer_params
    assert HYPERPARAMS_CONVERTER[ALGO_NAME] is convert_acer_params
    assert rl_zoo3.train.ExperimentManager is rl_zoo3.exp_manager.ExperimentManager
    assert issubclass(acer_experiment_manager_class(), rl_zoo3.exp_manager.ExperimentManager)


def test_rl_zoo3_internals_the_workarounds_rely_on() -> None:
    """
    sb3_acer.zoo's two workarounds of rl-zoo3 internals (no extension point exists for them) still find what they
    rely on. If this fails, rl-zoo3 changed under them: see the "rl-zoo3 internals" section of
    sb3_acer/zoo/manager.py.
    """
    import rl_zoo3

    broken = rl_zoo3_assumptions_broken()
    assert broken == [], f"rl-zoo3 {rl_zoo3.__version__} (workarounds written for {RL_ZOO3_CHECKED_VERSION}): {broken}"


def test_a_changed_rl_zoo3_is_detected_and_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """A train() that no longer builds the global ExperimentManager is reported, and zoo_train then refuses to run."""
    import rl_zoo3.train

    from sb3_acer.zoo import manager

    def train() -> None:  # builds its manager some other way
        pass

    monkeypatch.setattr(rl_zoo3.train, "train", train)
    broken = rl_zoo3_assumptions_broken()
    assert [line.split(":")[0] for line in broken] == ["_rl_zoo3_train_with_manager", "experiment_manager"]
    with pytest.raises(RuntimeError, match=r"rl-zoo3 2\.9\.2 that rl-zoo3 .* changed: _rl_zoo3_train_with_manager"):
        zoo_train(["--env", "CartPole-v1", "-n", "10"])
    # a broken assumption of the n_envs workaround stops tuning, not training
    monkeypatch.undo()
    monkeypatch.setattr(manager, "rl_zoo3_assumptions_broken", lambda: ["_with_n_envs_drawn_per_trial: changed"])
    manager._check_rl_zoo3("_rl_zoo3_train_with_manager", "experiment_manager")
    with pytest.raises(RuntimeError, match="_with_n_envs_drawn_per_trial: changed"):
        manager._check_rl_zoo3("_with_n_envs_drawn_per_trial")


def test_zoo_train_runs_the_acer_manager_and_restores_rl_zoo3(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """zoo_train runs rl-zoo3's train() with the ACER manager, and leaves rl_zoo3.train as it found it."""
    import rl_zoo3.exp_manager
    import rl_zoo3.train

    manager_class = acer_experiment_manager_class()
    used: list[type] = []
    setup_experiment = manager_class.setup_experiment

    def recording_setup_experiment(self: Any) -> Any:
        used.append(type(self))
        assert rl_zoo3.train.ExperimentManager is manager_class  # during the run only
        return setup_experiment(self)

    monkeypatch.setattr(manager_class, "setup_experiment", recording_setup_experiment)
    monkeypatch.chdir(tmp_path)
    zoo_train(["--env", "CartPole-v1", "-n", "40", "-f", str(tmp_path), "--eval-freq", "-1", "--verbose", "0", *FAST])
    assert used == [manager_class]
    assert rl_zoo3.train.ExperimentManager is rl_zoo3.exp_manager.ExperimentManager
    assert ACER.load(tmp_path / "acer" / "CartPole-v1_1" / "CartPole-v1.zip").num_timesteps == 40


@pytest.mark.parametrize("args", [[], ["-params", "learning_rate:'lin_1e-3'", "policy_kwargs:dict(net_arch=[32])"]])
def test_experiment_manager_builds_what_train_py_trains(trained: Path, tmp_path: Path, args: list[str]) -> None:
    """experiment_manager() of a scripts/train.py command line builds the model that command trains."""
    import rl_zoo3.exp_manager
    import rl_zoo3.train

    command = ["--env", "CartPole-v1", "-n", "2000", "--seed", "1", "--eval-freq", "1000", "--eval-episodes", "2"]
    manager = experiment_manager([*command, "-f", str(tmp_path), *FAST, *args])
    assert type(manager) is acer_experiment_manager_class()
    assert rl_zoo3.train.ExperimentManager is rl_zoo3.exp_manager.ExperimentManager
    assert (manager.n_timesteps, manager.seed, manager.eval_freq, manager.log_interval) == (2000, 1, 1000, -1)
    model, _ = manager.setup_experiment()
    assert isinstance(model, ACER)
    if not args:  # the trained fixture is this command line
        saved = ACER.load(trained / "acer" / "CartPole-v1_1" / "CartPole-v1.zip")
        assert hyperparameters(model) == hyperparameters(saved)
    else:
        assert model.lr_schedule(0.5) == pytest.approx(5e-4) and model.policy_kwargs == {"net_arch": [32]}


@pytest.mark.parametrize(
    "args, expected",
    [
        ([], ["--conf-file", str(CONFIG), "--algo", "acer"]),
        (["--algo", "acer"], ["--conf-file", str(CONFIG), "--algo", "acer"]),
        (["--algo=acer", "-conf", "my.yml"], ["--algo=acer", "-conf", "my.yml"]),
        (["--conf-file=my.yml"], ["--algo", "acer", "--conf-file=my.yml"]),
        (["--conf", "my.yml"], ["--algo", "acer", "--conf", "my.yml"]),
        (["--algo", "ppo"], ["--algo", "ppo"]),
        (["--al", "ppo"], ["--al", "ppo"]),
    ],
)
def test_default_algo_and_conf_file(args: list[str], expected: list[str]) -> None:
    assert _zoo_args(args, CONFIG, with_conf=True) == expected


# ---------------------------------------------------------------------------------- sampler


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v1"])
def test_sampled_params_build_acer(env_id: str) -> None:
    """Every draw is valid ACER arguments; the converter maps trial.params to the same arguments."""
    env = gym.make(env_id)
    n_actions = env.action_space.shape[0] if isinstance(env.action_space, gym.spaces.Box) else 0
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0), direction="maximize")
    for _ in range(8):
        trial = study.ask()
        n_envs = int(trial.suggest_categorical("n_envs", list(N_ENVS_CHOICES)))
        params = sample_acer_params(trial, n_actions, n_envs, {})
        assert "n_envs" not in params
        assert 0.9 <= params["gamma"] < 1.0 and 0.9 <= params["average_decay"] < 1.0
        assert ("log_std_init" in params["policy_kwargs"]) == (n_actions > 0)
        assert (params.get("trust_region_space") in ("statistics", "probabilities")) == (n_actions == 0)
        model = ACER("MlpPolicy", make_vec_env(env_id, n_envs=n_envs), **params)
        assert model.replay_buffer.buffer_size >= model.n_steps
        converted = convert_acer_params(trial.params)
        assert converted.pop("n_envs") == n_envs
        expected = sample_acer_params(trial, n_actions, n_envs, {})  # same values: the trial has them
        assert converted == expected
        study.tell(trial, 0.0)


def _manager(
    tmp_path: Path, env_id: str, n_timesteps: int, optimize: bool, hyperparams: dict[str, Any], config: Path = CONFIG
) -> Any:
    """The experiment manager for ACER that zoo_train runs, in this process."""
    register_acer()
    manager_class = acer_experiment_manager_class()
    return manager_class(
        argparse.Namespace(env_kwargs=None),
        ALGO_NAME,
        env_id,
        str(tmp_path / "logs"),
        n_timesteps=n_timesteps,
        eval_freq=-1,
        n_eval_episodes=1,
        hyperparams=hyperparams,
        optimize_hyperparameters=optimize,
        n_evaluations=1,
        seed=0,
        log_interval=-1,
        verbose=0,
        device="cpu",
        config=str(config),
    )


def test_trials_draw_n_envs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The manager creates each trial's training envs with the n_envs drawn for it."""
    manager = _manager(tmp_path, "CartPole-v1", 200, True, {"replay_start": 0})
    assert manager.setup_experiment() is None  # optimisation mode: no model yet
    assert manager.n_envs == 8  # the YAML's
    created: list[int] = []
    create_envs = manager.create_envs

    def recording_create_envs(n_envs: int, eval_env: bool = False, no_log: bool = False) -> Any:
        if not eval_env:
            created.append(n_envs)
        return create_envs(n_envs, eval_env=eval_env, no_log=no_log)

    monkeypatch.setattr(manager, "create_envs", recording_create_envs)
    fixed = {"n_steps": 5, "batch_size": 8, "replay_ratio": 1, "buffer_size": 5000, "net_arch": "tiny"}
    for n_envs in (2, 4):
        params = {**fixed, "n_envs": n_envs, "learning_rate": 1e-3, "truncation_clip": 10.0, "trust_region_delta": 1.0}
        params.update(one_minus_average_decay=0.01, ent_coef=0.01, q_coef=0.5, one_minus_gamma=0.01, activation_fn="tanh")
        params.update(trust_region_space="probabilities")
        value = manager.objective(optuna.trial.FixedTrial(params))
        assert np.isfinite(value)
    assert created == [2, 4]
    assert manager.n_envs == 8


# ---------------------------------------------------------------------------------- the YAML


def _yaml_cases() -> list[Any]:
    entries = {}
    for config in (CONFIG, LSTM_CONFIG, ATARI100K_CONFIG):
        with open(config) as file:
            entries.update({(config, key): entry for key, entry in yaml.safe_load(file).items()})
    needs = {
        "LunarLander": "Box2D",
        "Cheetah": "mujoco",
        "Hopper": "mujoco",
        "Walker": "mujoco",
        "Ant": "mujoco",
        "Humanoid": "mujoco",
        "Maze": "gymnasium_robotics",
        "atari": "ale_py",
    }
    cases = []
    for config, key in entries:
        module = next((module for part, module in needs.items() if part in key), None)
        missing = module is not None and importlib.util.find_spec(module) is None
        marks = [pytest.mark.skipif(missing, reason=f"{module} is not installed")]
        cases.append(pytest.param(config, key, marks=marks, id=f"{config.stem}:{key}"))
    return cases


def test_yaml_entries() -> None:
    """Every required entry is there, each says whether it was measured, and the special entries use the right policy."""
    with open(CONFIG) as file:
        text = file.read()
    entries = yaml.safe_load(text)
    expected = {"CartPole-v1", "Acrobot-v1", "LunarLander-v3", "MountainCar-v0", "atari", "Pendulum-v1"}
    expected |= {"LunarLanderContinuous-v3", "HalfCheetah-v5", "Hopper-v5", "Walker2d-v5", "Ant-v5", "Humanoid-v5"}
    expected |= {"PointMaze_UMaze-v3", "CartPoleNoVel-v1", "PendulumNoVel-v1"}
    assert set(entries) == expected
    assert text.count("# untuned starting point") + text.count("# Tuned") == len(entries)
    assert entries["atari"]["policy"] == "CnnPolicy" and entries["atari"]["frame_stack"] == 4
    assert entries["PointMaze_UMaze-v3"]["policy"] == "MultiInputPolicy"
    assert entries["CartPoleNoVel-v1"]["policy"] == entries["PendulumNoVel-v1"]["policy"] == "MlpLstmPolicy"
    with open(LSTM_CONFIG) as file:
        lstm_entries = yaml.safe_load(file)
    assert set(lstm_entries) == {"atari"} and lstm_entries["atari"]["policy"] == "CnnLstmPolicy"


@pytest.mark.parametrize("config, key", _yaml_cases())
def test_yaml_entry_trains(config: Path, key: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each entry builds its envs and model through the zoo and makes on-policy and replayed updates."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working folder
    with open(config) as file:
        entry = yaml.safe_load(file)[key]
    n_timesteps = 3 * entry.get("n_envs", 1) * entry.get("n_steps", 20)  # three train() calls
    env_id = "PongNoFrameskip-v4" if key == "atari" else key
    _import_env_packages(env_id)
    manager = _manager(tmp_path, env_id, n_timesteps, False, {"replay_start": 0}, config)
    model, _ = manager.setup_experiment()
    assert isinstance(model, ACER) and model.n_envs == entry.get("n_envs", 1)
    assert type(model.policy).__name__.endswith("LstmPolicy") == ("Lstm" in entry["policy"])
    manager.learn(model)
    assert model.num_timesteps == n_timesteps
    assert model._n_updates > 3  # replayed updates too


# ---------------------------------------------------------------------------------- the scripts


def test_train_saves_model_config_and_buffer(trained: Path) -> None:
    run = trained / "acer" / "CartPole-v1_1"
    for name in ("CartPole-v1.zip", "replay_buffer.pkl", "evaluations.npz", "CartPole-v1/config.yml"):
        assert (run / name).is_file(), name
    model = ACER.load(run / "CartPole-v1.zip")
    with open(CONFIG) as file:
        entry = yaml.safe_load(file)["CartPole-v1"]
    assert model.num_timesteps == 2000 and model.n_steps == entry["n_steps"] and model.replay_ratio == entry["replay_ratio"]
    assert model.buffer_size == 4000 and model.replay_start == 200  # -params overrode the YAML


def test_enjoy_runs_saved_model(trained: Path, tmp_path: Path) -> None:
    output = _run(ENJOY, "--env", "CartPole-v1", "-f", str(trained), "--no-render", "-n", "300", cwd=tmp_path)
    assert "Episode Reward" in output


def test_enjoy_allocates_one_segment_per_env(trained: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The agent zoo_enjoy runs has a replay buffer of n_steps rows per env, not the capacity it was trained with."""
    from rl_zoo3.utils import ALGOS

    buffers: list[Any] = []
    predict = ACER.predict

    def recording_predict(self: ACER, *args: Any, **kwargs: Any) -> Any:
        buffers.append(self.replay_buffer)
        return predict(self, *args, **kwargs)

    monkeypatch.setattr(ACER, "predict", recording_predict)
    zoo_enjoy(["--env", "CartPole-v1", "-f", str(trained), "--no-render", "-n", "20", "--verbose", "0"])
    assert len(buffers) == 20 and all(buffer is buffers[0] for buffer in buffers)
    path = trained / "acer" / "CartPole-v1_1" / "CartPole-v1.zip"
    full = ACER.load(path).replay_buffer  # the training capacity: buffer_size 4000 over 8 envs
    buffer = buffers[0]
    assert (full.buffer_size, full.n_envs) == (500, 8)
    assert (buffer.buffer_size, buffer.n_envs) == (5, 8)  # n_steps rows of 8 envs
    assert buffer.observations.nbytes * 100 == full.observations.nbytes
    assert ALGOS[ALGO_NAME] is ACER  # registered for the length of the run only


def test_evaluation_load(trained: Path, tmp_path: Path) -> None:
    """EvaluationACER.load: the smallest buffer ACER accepts, for the saved or the given n_envs and n_steps."""
    path = tmp_path / "agent.zip"
    shutil.copy(trained / "acer" / "CartPole-v1_1" / "CartPole-v1.zip", path)
    assert evaluation_buffer_size(path) == 8 * 5 and evaluation_buffer_size(tmp_path / "agent") == 40
    model = EvaluationACER.load(path)
    assert type(model) is ACER and model.buffer_size == 40 and model.replay_buffer.buffer_size == 5
    assert model.num_timesteps == 2000 and model.n_steps == 5
    env = make_vec_env("CartPole-v1", n_envs=2)
    with open(path, "rb") as file:
        assert evaluation_buffer_size(file, env, n_steps=3) == 6 and file.tell() == 0
        model = EvaluationACER.load(file, env=env, n_steps=3)
    assert (model.n_envs, model.buffer_size, model.replay_buffer.buffer_size) == (2, 6, 3)
    assert EvaluationACER.load(path, buffer_size=800).replay_buffer.buffer_size == 100  # given: kept


def test_continue_training_with_replay_buffer(trained: Path, tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    agent = trained / "acer" / "CartPole-v1_1" / "CartPole-v1.zip"
    args = [
        "--env",
        "CartPole-v1",
        "-n",
        "1000",
        "-f",
        str(logs),
        "--eval-freq",
        "-1",
        "-i",
        str(agent),
        "--save-replay-buffer",
    ]
    output = _run(TRAIN, *args, *FAST, cwd=tmp_path)
    assert "Loading pretrained agent" in output and "Loading replay buffer" in output
    with open(logs / "acer" / "CartPole-v1_1" / "replay_buffer.pkl", "rb") as file:
        buffer = pickle.load(file)
    # 2000 then 1000 steps of 8 envs: 375 steps per env, in a buffer of 4000 // 8 = 500
    assert buffer.pos == 375 and not buffer.full
    # -i goes on counting from the loaded agent (rl-zoo3 alone would restart at 0)
    assert ACER.load(logs / "acer" / "CartPole-v1_1" / "CartPole-v1.zip").num_timesteps == 3000


# ---------------------------------------------------------------------------------- tuning


def _optimize_args(logs: Path, storage: str, seed: int) -> list[str]:
    return [
        *("--env", "CartPole-v1", "-f", str(logs), "-optimize", "--n-trials", "2", "--n-jobs", "1"),
        *("--n-timesteps", "500", "--eval-episodes", "2", "--storage", storage, "--study-name", "acer-cartpole"),
        *("--no-optim-plots", "--seed", str(seed), "-params", "replay_start:100"),
    ]


def _two_workers(tmp_path: Path, storage: str, optuna_storage: Any) -> None:
    """Two tuning processes started together on one study: all their trials land in it."""
    optuna.create_study(storage=optuna_storage, study_name="acer-cartpole", direction="maximize")
    workers = [
        subprocess.Popen(
            [sys.executable, str(TRAIN), *_optimize_args(tmp_path / "logs", storage, seed)],
            cwd=tmp_path,
            env=ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for seed in (1, 2)
    ]
    outputs = [worker.communicate(timeout=300)[0] for worker in workers]
    for worker, output in zip(workers, outputs):
        assert worker.returncode == 0, output[-5000:]
    study = optuna.load_study(storage=optuna_storage, study_name="acer-cartpole")
    finished = [
        trial for trial in study.trials if trial.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    ]
    complete = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(finished) == 4 and len(complete) >= 2
    assert all("n_envs" in trial.params and "replay_ratio" in trial.params for trial in complete)
    assert all("gamma" in trial.user_attrs for trial in complete)


def test_optimize_two_workers_sqlite(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    _two_workers(tmp_path, storage, storage)


@pytest.mark.slow
def test_optimize_two_workers_journal(tmp_path: Path) -> None:
    from optuna.storages.journal import JournalFileBackend

    storage = str(tmp_path / "study.log")
    backend = JournalFileBackend(storage)
    _two_workers(tmp_path, storage, optuna.storages.JournalStorage(backend))


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@contextlib.contextmanager
def local_postgresql() -> Iterator[str]:
    """
    A local PostgreSQL server (Debian's postgresql) for the length of the block; yields its SQLAlchemy URL.

    Skips the test where the server binaries or a driver are missing.
    """
    if shutil.which("initdb") is None or shutil.which("pg_ctl") is None:
        pytest.skip("PostgreSQL server binaries (initdb, pg_ctl) are not installed")
    driver = next((name for name in ("psycopg", "psycopg2") if importlib.util.find_spec(name) is not None), None)
    if driver is None:
        pytest.skip("no PostgreSQL driver for SQLAlchemy (pip install 'psycopg[binary]')")
    prefix: list[str] = []
    if os.geteuid() == 0:  # initdb refuses root: run the server as an unprivileged user
        user = next((name for name in ("postgres", "nobody") if shutil.which("runuser") and _user_exists(name)), None)
        if user is None:
            pytest.skip("running as root without a user to start PostgreSQL as")
        prefix = ["runuser", "-u", user, "--"]
    folder = Path(tempfile.mkdtemp(prefix="acer-pg-"))  # outside tmp_path: the server's user must reach it
    if prefix:
        shutil.chown(folder, prefix[2])
    data, port = folder / "data", _free_port()
    try:
        subprocess.run([*prefix, "initdb", "-D", str(data), "--auth=trust", "-U", "postgres"], check=True, capture_output=True)
        server = ["-o", f"-h 127.0.0.1 -p {port} -k {folder}", "-l", str(folder / "server.log"), "-w"]
        subprocess.run([*prefix, "pg_ctl", "-D", str(data), *server, "start"], check=True, capture_output=True, timeout=60)
        try:
            url = f"postgresql+{driver}://postgres@127.0.0.1:{port}/postgres"
            _wait_for_server(url)
            yield url
        finally:
            subprocess.run([*prefix, "pg_ctl", "-D", str(data), "-m", "fast", "-w", "stop"], capture_output=True, timeout=60)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _wait_for_server(url: str, timeout: float = 30) -> None:
    """The server accepts connections shortly after pg_ctl returns: wait for it (without creating Optuna's tables)."""
    import sqlalchemy

    deadline = time.monotonic() + timeout
    while True:
        engine = sqlalchemy.create_engine(url, poolclass=sqlalchemy.pool.NullPool)
        try:
            with engine.connect() as connection:
                connection.execute(sqlalchemy.text("SELECT 1"))
            return
        except sqlalchemy.exc.OperationalError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)
        finally:
            engine.dispose()


@pytest.mark.slow
def test_optimize_two_workers_postgresql(tmp_path: Path) -> None:
    """A local PostgreSQL server, two workers on one study through its URL."""
    with local_postgresql() as url:
        _two_workers(tmp_path, url, url)


def _user_exists(name: str) -> bool:
    import pwd

    try:
        pwd.getpwnam(name)
    except KeyError:
        return False
    return True


@pytest.mark.slow
def test_atari_entry_trains_pong(tmp_path: Path) -> None:
    """The atari entry as it is trains Pong for 20k steps (replay from 5k steps, to exercise it)."""
    if importlib.util.find_spec("ale_py") is None:
        pytest.skip("ale-py is not installed")
    args = ["--env", "PongNoFrameskip-v4", "-n", "20000", "-f", str(tmp_path / "logs"), "--eval-freq", "-1"]
    output = _run(TRAIN, *args, "-params", "replay_start:5000", cwd=tmp_path, timeout=3000)
    assert "Saving to" in output
    model = ACER.load(tmp_path / "logs" / "acer" / "PongNoFrameskip-v4_1" / "PongNoFrameskip-v4.zip")
    assert model.num_timesteps >= 20000


def test_sampler_tunes_lstm_hidden_size_for_lstm_policies() -> None:
    """In a trial of an LSTM entry the sampler draws lstm_hidden_size into policy_kwargs; for the others it does not."""
    from sb3_acer.zoo import sampler

    params = {"n_steps": 5, "batch_size": 8, "replay_ratio": 1, "buffer_size": 5000, "net_arch": "tiny"}
    params.update(learning_rate=1e-3, truncation_clip=10.0, trust_region_delta=1.0, one_minus_average_decay=0.01)
    params.update(ent_coef=0.01, q_coef=0.5, one_minus_gamma=0.01, activation_fn="tanh", lstm_hidden_size=32)
    params.update(trust_region_space="statistics")
    sampler._trial_context.policy = "MlpLstmPolicy"
    try:
        recurrent = sampler.sample_acer_params(optuna.trial.FixedTrial(params), 0, 8, {})
    finally:
        sampler._trial_context.policy = None
    feedforward = sampler.sample_acer_params(optuna.trial.FixedTrial(params), 0, 8, {})
    assert recurrent["policy_kwargs"]["lstm_hidden_size"] == 32
    assert "lstm_hidden_size" not in feedforward["policy_kwargs"]
    model = ACER("MlpLstmPolicy", "CartPole-v1", **{**recurrent, "gamma": recurrent["gamma"]})
    assert model.policy.lstm_hidden_size == 32


def test_sampler_tunes_random_shift_for_image_policies() -> None:
    """In a trial of a CnnPolicy or CnnLstmPolicy entry the sampler draws random_shift; for the others it does not."""
    from sb3_acer import CnnPolicy
    from sb3_acer.zoo import sampler

    params = {"n_steps": 5, "batch_size": 8, "replay_ratio": 1, "buffer_size": 5000, "net_arch": "tiny"}
    params.update(learning_rate=1e-3, truncation_clip=10.0, trust_region_delta=1.0, one_minus_average_decay=0.01)
    params.update(ent_coef=0.01, q_coef=0.5, one_minus_gamma=0.01, activation_fn="tanh", lstm_hidden_size=32)
    params.update(trust_region_space="statistics", random_shift=4)
    drawn = {}
    for policy in ("CnnPolicy", CnnPolicy, "CnnLstmPolicy", "MlpPolicy", "MultiInputPolicy", None):
        sampler._trial_context.policy = policy
        try:
            drawn[policy] = sampler.sample_acer_params(optuna.trial.FixedTrial(params), 0, 8, {}).get("random_shift")
        finally:
            sampler._trial_context.policy = None
    assert drawn == {"CnnPolicy": 4, CnnPolicy: 4, "CnnLstmPolicy": 4, "MlpPolicy": None, "MultiInputPolicy": None, None: None}


#: A trial's values for a Box-action entry with a fixed std (no ent_coef: the sampler does not draw it there)
FIXED_STD_TRIAL_PARAMS: dict[str, Any] = dict(
    n_steps=5,
    batch_size=8,
    replay_ratio=1,
    buffer_size=5000,
    net_arch="tiny",
    learning_rate=1e-3,
    truncation_clip=10.0,
    trust_region_delta=1.0,
    one_minus_average_decay=0.01,
    q_coef=0.5,
    one_minus_gamma=0.01,
    activation_fn="tanh",
    log_std_init=-1.0,
)


def test_sampler_leaves_ent_coef_of_a_fixed_std_entry() -> None:
    """A trial of an entry with a fixed std (Box actions) draws no ent_coef; with a learned std or Discrete it does."""
    from sb3_acer.zoo import sampler

    params = FIXED_STD_TRIAL_PARAMS

    def draw(policy_kwargs: dict[str, Any] | None, n_actions: int, **extra: Any) -> dict[str, Any]:
        sampler._trial_context.policy_kwargs = policy_kwargs
        try:  # FixedTrial raises ValueError for a parameter it was not given
            return sampler.sample_acer_params(optuna.trial.FixedTrial({**params, **extra}), n_actions, 2, {})
        finally:
            sampler._trial_context.policy_kwargs = None

    fixed = draw({"learn_std": False}, 1)
    assert "ent_coef" not in fixed and fixed["policy_kwargs"]["learn_std"] is False
    assert fixed["policy_kwargs"]["log_std_init"] == -1.0
    with pytest.raises(ValueError, match="ent_coef"):
        draw({"learn_std": True}, 1)
    assert draw({"learn_std": True}, 1, ent_coef=0.01)["ent_coef"] == 0.01
    assert draw(None, 1, ent_coef=0.02)["ent_coef"] == 0.02
    assert draw({"learn_std": False}, 0, ent_coef=0.03, trust_region_space="statistics")["ent_coef"] == 0.03
    model = ACER("MlpPolicy", "Pendulum-v1", **fixed)
    assert not model.policy.distribution.learn_std


def test_trial_of_a_fixed_std_entry_draws_no_ent_coef(tmp_path: Path) -> None:
    """Through the manager: the entry's policy_kwargs reach the sampler, so a fixed-std trial never asks for ent_coef."""
    overrides = {"replay_start": 0, "policy_kwargs": dict(learn_std=False, net_arch=[16])}
    manager = _manager(tmp_path, "Pendulum-v1", 200, True, overrides)
    assert manager.setup_experiment() is None
    # FixedTrial raises ValueError for a parameter it was not given (here ent_coef, if the sampler drew it)
    assert np.isfinite(manager.objective(optuna.trial.FixedTrial({**FIXED_STD_TRIAL_PARAMS, "n_envs": 2})))

"""Reliability: tuning workers started at the same moment on one study; training killed (SIGKILL) and resumed."""

import os
import pickle
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rl_zoo3")  # the zoo extra: pip install -e ".[zoo]"
pytest.importorskip("optuna")

import numpy as np
import optuna
import sqlalchemy
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecNormalize
from test_zoo import local_postgresql

from sb3_acer import ACER
from sb3_acer.zoo import AtomicCheckpointCallback, checkpoint_files, latest_checkpoint, prepare_study
from sb3_acer.zoo import checkpoints as zoo_checkpoints
from sb3_acer.zoo import storage as zoo_storage

ROOT = Path(__file__).resolve().parent.parent
TRAIN = ROOT / "scripts" / "train.py"
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

optuna.logging.set_verbosity(optuna.logging.WARNING)

# ---------------------------------------------------------------------------------- workers that start together

# Runs scripts/train.py once every worker has imported its libraries, so that all reach the storage at the same moment
WORKER = r"""
import os, runpy, sys, time
import optuna, rl_zoo3.train, sqlalchemy, torch, sb3_acer.zoo  # the slow imports, before the start signal
ready, go, script, *args = sys.argv[1:]
open(ready, "w").close()
while not os.path.exists(go):
    time.sleep(0.001)
sys.argv = [script, *args]
runpy.run_path(script, run_name="__main__")
"""


def _tuning_args(storage: str, logs: Path, seed: int) -> list[str]:
    """One random trial of 200 steps without replay (cheap updates), evaluated once on one episode."""
    return [
        *("--env", "CartPole-v1", "-n", "200", "-optimize", "--n-trials", "1", "--n-jobs", "1"),
        *("--sampler", "random", "--pruner", "none", "--n-evaluations", "1", "--eval-episodes", "1"),
        *("--storage", storage, "--study-name", "s", "-f", str(logs), "--no-optim-plots", "--seed", str(seed)),
        *("-params", "replay_start:1000000"),
    ]


def _start_together(tmp_path: Path, storage: str, n_workers: int = 4) -> list[str]:
    """Start ``n_workers`` tuning workers on ``storage`` at the same moment; return their outputs once all exited."""
    go = tmp_path / "go"
    workers, logs = [], []
    for index in range(n_workers):
        log = open(tmp_path / f"worker{index}.txt", "w+")  # a file, not a pipe that a chatty worker could fill
        logs.append(log)
        args = [str(tmp_path / f"ready{index}"), str(go), str(TRAIN), *_tuning_args(storage, tmp_path / "logs", index)]
        command = [sys.executable, "-c", WORKER, *args]
        workers.append(subprocess.Popen(command, cwd=tmp_path, env=ENV, stdout=log, stderr=subprocess.STDOUT))
    try:
        deadline = time.monotonic() + 120
        while not all((tmp_path / f"ready{index}").exists() for index in range(n_workers)):
            assert all(worker.poll() is None for worker in workers), "a worker exited before the start"
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.01)
        go.touch()
        for worker in workers:
            worker.wait(timeout=300)
    finally:
        for worker in workers:
            if worker.poll() is None:
                worker.kill()
    outputs = []
    for worker, log in zip(workers, logs):
        log.seek(0)
        outputs.append(log.read())
        log.close()
        assert worker.returncode == 0, outputs[-1][-5000:]
    return outputs


def _assert_all_trials_finished(optuna_storage: Any, n_trials: int) -> None:
    study = optuna.load_study(storage=optuna_storage, study_name="s")
    states = [trial.state for trial in study.trials]
    assert states == [optuna.trial.TrialState.COMPLETE] * n_trials, states
    assert all("n_envs" in trial.params for trial in study.trials)


def test_workers_started_together_sqlite(tmp_path: Path) -> None:
    """4 workers at once on a fresh sqlite file: with rl-zoo3 alone some crash (``table ... already exists``)."""
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    outputs = _start_together(tmp_path, storage)
    assert not any("Traceback" in output for output in outputs)
    _assert_all_trials_finished(storage, 4)


def test_workers_started_together_journal(tmp_path: Path) -> None:
    """4 workers at once on a fresh journal file (rl-zoo3 opens ``*.log`` as Optuna's JournalStorage)."""
    from optuna.storages.journal import JournalFileBackend

    storage = tmp_path / "journal" / "study.log"  # a folder that does not exist yet
    outputs = _start_together(tmp_path, str(storage))
    assert not any("Traceback" in output for output in outputs)
    _assert_all_trials_finished(optuna.storages.JournalStorage(JournalFileBackend(str(storage))), 4)


@pytest.mark.slow
def test_workers_started_together_postgresql(tmp_path: Path) -> None:
    """4 workers at once on a fresh PostgreSQL database (a local server)."""
    with local_postgresql() as url:
        outputs = _start_together(tmp_path, url)
        assert not any("Traceback" in output for output in outputs)
        _assert_all_trials_finished(url, 4)


def test_prepare_study_retries_database_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A creation that fails with a database error (another worker creating the schema) is tried again."""
    storage = f"sqlite:///{tmp_path / 'new' / 'study.db'}"  # the folder is created too
    open_storage = zoo_storage._open_storage
    failures = ["table alembic_version already exists", "database is locked"]

    def flaky_open_storage(url: str) -> Any:
        if failures:
            raise sqlalchemy.exc.OperationalError("CREATE TABLE alembic_version", {}, Exception(failures.pop(0)))
        return open_storage(url)

    monkeypatch.setattr(zoo_storage, "_open_storage", flaky_open_storage)
    monkeypatch.setattr(zoo_storage.time, "sleep", lambda seconds: None)
    prepare_study(storage, "s")
    assert failures == []
    study = optuna.load_study(storage=storage, study_name="s")
    assert study.direction == optuna.study.StudyDirection.MAXIMIZE and study.trials == []
    assert (tmp_path / "new" / "study.db.lock").is_file()

    prepare_study(storage, "s")  # an existing study is opened, not created again
    assert [summary.study_name for summary in optuna.get_all_study_summaries(storage)] == ["s"]


def test_prepare_study_gives_up(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A storage that keeps failing raises its error after the given number of attempts."""
    calls: list[str] = []

    def broken_open_storage(url: str) -> Any:
        calls.append(url)
        raise sqlalchemy.exc.OperationalError("SELECT 1", {}, Exception("connection refused"))

    monkeypatch.setattr(zoo_storage, "_open_storage", broken_open_storage)
    monkeypatch.setattr(zoo_storage.time, "sleep", lambda seconds: None)
    with pytest.raises(sqlalchemy.exc.OperationalError, match="connection refused"):
        prepare_study(f"sqlite:///{tmp_path / 'study.db'}", "s", attempts=3)
    assert len(calls) == 3


def test_creation_lock_by_storage(tmp_path: Path) -> None:
    """sqlite files get a file lock next to them; journal files none (Optuna locks the journal itself)."""
    assert zoo_storage._sqlite_database(f"sqlite:///{tmp_path / 'a.db'}") == tmp_path / "a.db"
    assert zoo_storage._sqlite_database("sqlite:///relative.db") == Path("relative.db")
    for storage in ("sqlite://", "sqlite:///:memory:", str(tmp_path / "study.log"), "postgresql://u@host/db"):
        assert zoo_storage._sqlite_database(storage) is None
    assert zoo_storage._is_postgresql("postgresql+psycopg://u@host/db") and not zoo_storage._is_postgresql("mysql://u@h/db")
    with zoo_storage._storage_creation_lock(str(tmp_path / "study.log"), timeout=1):
        assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------------- checkpoints


def _small_model(n_envs: int = 2) -> ACER:
    env = VecNormalize(make_vec_env("CartPole-v1", n_envs=n_envs, seed=0))
    return ACER("MlpPolicy", env, n_steps=5, buffer_size=400, replay_start=50, policy_kwargs=dict(net_arch=[16]), seed=0)


def test_atomic_checkpoint_writes_model_last(tmp_path: Path) -> None:
    """Same files as SB3's CheckpointCallback; when the model file appears, its replay buffer and statistics are there."""
    model = _small_model()
    seen: dict[str, list[str]] = {}
    save = model.save

    def recording_save(path: Any, *args: Any, **kwargs: Any) -> None:
        seen[str(path)] = sorted(item.name for item in tmp_path.iterdir())
        save(path, *args, **kwargs)

    model.save = recording_save  # type: ignore[method-assign]
    callback = AtomicCheckpointCallback(50, str(tmp_path), save_replay_buffer=True, save_vecnormalize=True)
    model.learn(200, callback=callback)
    assert sorted(item.name for item in tmp_path.iterdir()) == [
        "rl_model_100_steps.zip",
        "rl_model_200_steps.zip",
        "rl_model_replay_buffer_100_steps.pkl",
        "rl_model_replay_buffer_200_steps.pkl",
        "rl_model_vecnormalize_100_steps.pkl",
        "rl_model_vecnormalize_200_steps.pkl",
    ]
    (first, before_first), (_, before_second) = seen.items()
    # the model is written to a temporary name, then renamed
    assert first.endswith(".tmp") and Path(first).name.startswith("rl_model_100_steps.zip.")
    assert before_first == ["rl_model_replay_buffer_100_steps.pkl", "rl_model_vecnormalize_100_steps.pkl"]
    assert {"rl_model_replay_buffer_200_steps.pkl", "rl_model_vecnormalize_200_steps.pkl"} <= set(before_second)
    assert "rl_model_200_steps.zip" not in before_second
    assert ACER.load(tmp_path / "rl_model_200_steps.zip").num_timesteps == 200


def test_atomic_write_leaves_no_partial_file(tmp_path: Path) -> None:
    """A write that fails half-way (as a kill would stop it) leaves neither the file nor its temporary copy."""
    target = tmp_path / "rl_model_100_steps.zip"

    def half_write(path: str) -> None:
        with open(path, "wb") as file:
            file.write(b"PK\x03\x04 half a zip")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        zoo_checkpoints._write_atomically(str(target), half_write)
    assert list(tmp_path.iterdir()) == []
    zoo_checkpoints._write_atomically(str(target), lambda path: Path(path).write_bytes(b"whole"))
    assert [item.name for item in tmp_path.iterdir()] == [target.name] and target.read_bytes() == b"whole"


def test_checkpoint_names(tmp_path: Path) -> None:
    assert checkpoint_files(tmp_path / "rl_model_1200_steps.zip") == (
        tmp_path / "rl_model_replay_buffer_1200_steps.pkl",
        tmp_path / "rl_model_vecnormalize_1200_steps.pkl",
    )
    assert checkpoint_files(tmp_path / "CartPole-v1.zip") is None and checkpoint_files("best_model.zip") is None
    assert latest_checkpoint(tmp_path) is None
    for name in ("rl_model_900_steps.zip", "rl_model_1200_steps.zip", "rl_model_replay_buffer_5000_steps.pkl"):
        (tmp_path / name).touch()
    (tmp_path / "rl_model_1500_steps.zip.123.tmp").touch()  # a write killed half-way
    (tmp_path / "other_3000_steps.zip").touch()
    assert latest_checkpoint(tmp_path) == tmp_path / "rl_model_1200_steps.zip"  # by steps, not by name
    assert latest_checkpoint(tmp_path, name_prefix="other") == tmp_path / "other_3000_steps.zip"


# ---------------------------------------------------------------------------------- killed and resumed


def _kill_after_checkpoint(command: list[str], folder: Path, cwd: Path, ready: str, min_steps: int) -> tuple[int, str]:
    """
    Run ``command`` until the checkpoint file ``ready`` (a pattern with ``{steps}``) of at least ``min_steps`` steps
    appears in ``folder``, then SIGKILL it.

    :return: the steps of the newest checkpoint and the output of the killed run
    """
    log_path = cwd / f"killed-{time.monotonic_ns()}.txt"
    with open(log_path, "w") as log:
        process = subprocess.Popen(command, cwd=cwd, env=ENV, stdout=log, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 240
            pattern = re.compile("^" + re.escape(ready).replace(re.escape("{steps}"), r"(\d+)") + "$")
            while True:
                found = [int(m.group(1)) for p in folder.glob("*") if (m := pattern.match(p.name)) and p.stat().st_size > 0]
                if found and max(found) >= min_steps:
                    break
                assert process.poll() is None, log_path.read_text()[-5000:]
                assert time.monotonic() < deadline, "no checkpoint appeared"
                time.sleep(0.02)
            process.send_signal(signal.SIGKILL)
            process.wait(timeout=60)
        finally:
            if process.poll() is None:
                process.kill()
    assert process.returncode == -signal.SIGKILL
    return max(found), log_path.read_text()


def _logged_timesteps(output: str) -> list[int]:
    return [int(value) for value in re.findall(r"\|\s+total_timesteps\s+\|\s+(\d+)\s+\|", output)]


def _load(path: Path) -> Any:
    with open(path, "rb") as file:
        return pickle.load(file)


ZOO_PARAMS = ["-params", "replay_start:200", "buffer_size:8000", "normalize:True", "policy_kwargs:dict(net_arch=[16])"]


def test_zoo_run_killed_resumes_from_checkpoint(tmp_path: Path) -> None:
    """
    ``--save-freq --save-replay-buffer``, SIGKILL after the second checkpoint, then ``-i`` on the newest checkpoint:
    the model, replay buffer and VecNormalize statistics are those of the checkpoint and go on from it.
    """
    killed_run = tmp_path / "logs" / "acer" / "CartPole-v1_1"
    common = ["--env", "CartPole-v1", "--eval-freq", "-1", "--save-freq", "1000", "--save-replay-buffer", *ZOO_PARAMS]
    command = [sys.executable, str(TRAIN), *common, "-n", "1000000", "-f", str(tmp_path / "logs"), "--seed", "1"]
    _, killed_output = _kill_after_checkpoint(command, killed_run, tmp_path, "rl_model_{steps}_steps.zip", 2000)
    checkpoint = latest_checkpoint(killed_run)
    assert checkpoint is not None
    steps = int(checkpoint.name.split("_")[2])
    assert steps >= 2000 and steps % 1000 == 0 and not (killed_run / "CartPole-v1.zip").exists()
    assert max(_logged_timesteps(killed_output), default=0) <= steps + 1000
    saved_buffer = _load(killed_run / f"rl_model_replay_buffer_{steps}_steps.pkl")
    saved_stats = _load(killed_run / f"rl_model_vecnormalize_{steps}_steps.pkl")
    # the checkpoint is taken in the callback of the step that reaches `steps`, before that step is stored
    assert saved_buffer.pos == steps // 8 - 1 and saved_stats.obs_rms.count > steps

    resumed = subprocess.run(
        [sys.executable, str(TRAIN), *common, "-n", "1000", "-f", str(tmp_path / "resumed"), "-i", str(checkpoint)],
        cwd=tmp_path,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=300,
    )
    output = resumed.stdout + resumed.stderr
    assert resumed.returncode == 0, output[-5000:]
    assert f"Loading replay buffer of the checkpoint: {killed_run / f'rl_model_replay_buffer_{steps}_steps.pkl'}" in output
    assert f"Loading VecNormalize stats of the checkpoint: {killed_run / f'rl_model_vecnormalize_{steps}_steps.pkl'}" in output
    run = tmp_path / "resumed" / "acer" / "CartPole-v1_1"

    # num_timesteps, the logged curve and the checkpoint names go on from the checkpoint
    model = ACER.load(run / "CartPole-v1.zip")
    assert model.num_timesteps == steps + 1000
    logged = _logged_timesteps(output)
    assert logged and min(logged) > steps and max(logged) <= steps + 1000
    later_checkpoint = ACER.load(run / f"rl_model_{steps + 1000}_steps.zip")
    assert later_checkpoint.num_timesteps == steps + 1000
    assert "learn" not in vars(later_checkpoint)  # no part of the zoo's resuming was saved with the model

    # the replay buffer goes on from the checkpoint's; the episodes open at the kill were closed there
    buffer = _load(run / "replay_buffer.pkl")
    assert buffer.pos == saved_buffer.pos + 1000 // 8 and not buffer.full
    seam = saved_buffer.newest
    np.testing.assert_array_equal(saved_buffer.observations[: seam + 1], buffer.observations[: seam + 1])
    assert np.all(np.maximum(buffer.terminated[seam], buffer.truncated[seam]) == 1)  # no trajectory across the kill
    assert (seam, 0) in buffer.terminal_observations or buffer.terminated[seam, 0]

    # the VecNormalize statistics go on from the checkpoint's (1000 steps and one reset of 8 envs later)
    stats = _load(run / "CartPole-v1" / "vecnormalize.pkl")
    assert stats.obs_rms.count == pytest.approx(saved_stats.obs_rms.count + 1000 + 8)


API_RUN = r"""
import sys
import torch as th
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize
from sb3_acer import ACER

th.set_num_threads(1)
env = VecNormalize(make_vec_env("CartPole-v1", n_envs=4, seed=0))
model = ACER("MlpPolicy", env, n_steps=5, buffer_size=4000, replay_start=200, policy_kwargs=dict(net_arch=[16]), seed=0)
checkpoints = CheckpointCallback(250, sys.argv[1], save_replay_buffer=True, save_vecnormalize=True)  # every 1000 steps
model.learn(10_000_000, callback=checkpoints)
"""


def test_python_api_run_killed_resumes_from_checkpoint(tmp_path: Path) -> None:
    """SB3's CheckpointCallback(save_replay_buffer=True, save_vecnormalize=True), SIGKILL, then load and learn on."""
    folder = tmp_path / "checkpoints"
    command = [sys.executable, "-c", API_RUN, str(folder)]
    # the statistics are written last: once they are there, the checkpoint is whole
    _kill_after_checkpoint(command, folder, tmp_path, "rl_model_vecnormalize_{steps}_steps.pkl", 1000)
    steps = max(
        int(path.name.split("_")[-2])
        for path in folder.glob("rl_model_vecnormalize_*_steps.pkl")
        if path.stat().st_size > 0 and path.with_name(f"rl_model_{path.name.split('_')[-2]}_steps.zip").is_file()
    )
    checkpoint = folder / f"rl_model_{steps}_steps.zip"
    replay_buffer_path, vec_normalize_path = checkpoint_files(checkpoint)  # type: ignore[misc]

    env = VecNormalize.load(str(vec_normalize_path), make_vec_env("CartPole-v1", n_envs=4, seed=1))
    saved_count = env.obs_rms.count
    assert saved_count > steps and env.training
    model = ACER.load(checkpoint, env=env)
    assert model.num_timesteps == steps
    updates = model._n_updates
    model.load_replay_buffer(replay_buffer_path)
    buffer = model.replay_buffer
    assert buffer.pos == steps // 4 - 1
    seam = buffer.newest
    # Closed on load (ACER.load_replay_buffer closes the open episodes): no trajectory joined across the kill
    assert np.all(np.maximum(buffer.terminated[seam], buffer.truncated[seam]) == 1)

    model.set_logger(configure(str(tmp_path / "resumed"), ["csv"]))
    model.learn(1000, reset_num_timesteps=False, callback=CheckpointCallback(250, str(folder), save_replay_buffer=True))
    assert model.num_timesteps == steps + 1000 and model._n_updates > updates
    assert (folder / f"rl_model_{steps + 1000}_steps.zip").is_file()
    assert buffer is model.replay_buffer and buffer.pos == steps // 4 - 1 + 250
    assert np.all(np.maximum(buffer.terminated[seam], buffer.truncated[seam]) == 1)
    assert env.obs_rms.count == pytest.approx(saved_count + 1000 + 4)
    with open(tmp_path / "resumed" / "progress.csv") as file:
        header, *rows = [line.strip().split(",") for line in file if line.strip()]
    logged = [int(float(row[header.index("time/total_timesteps")])) for row in rows]
    assert logged and min(logged) > steps and max(logged) <= steps + 1000


def _monitor_returns(folder: Path) -> np.ndarray:
    """Episode returns of a zoo run's Monitor files, in the order the episodes ended."""
    episodes: list[tuple[float, float]] = []
    for path in folder.glob("*.monitor.csv"):
        lines = path.read_text().splitlines()[2:]
        episodes.extend((float(t), float(r)) for r, _, t in (line.split(",") for line in lines))
    return np.array([r for _, r in sorted(episodes)])


@pytest.mark.slow
def test_resumed_learning_curve_continues(tmp_path: Path) -> None:
    """The YAML's CartPole entry killed after 12k steps and resumed: its returns go on at the level they had reached."""
    killed_run = tmp_path / "logs" / "acer" / "CartPole-v1_1"
    common = ["--env", "CartPole-v1", "--eval-freq", "-1", "--save-freq", "4000", "--save-replay-buffer", "--seed", "1"]
    command = [sys.executable, str(TRAIN), *common, "-n", "1000000", "-f", str(tmp_path / "logs")]
    _kill_after_checkpoint(command, killed_run, tmp_path, "rl_model_{steps}_steps.zip", 12000)
    checkpoint = latest_checkpoint(killed_run)
    assert checkpoint is not None
    before = _monitor_returns(killed_run)
    resumed = subprocess.run(
        [sys.executable, str(TRAIN), *common, "-n", "4000", "-f", str(tmp_path / "resumed"), "-i", str(checkpoint)],
        cwd=tmp_path,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert resumed.returncode == 0, (resumed.stdout + resumed.stderr)[-5000:]
    after = _monitor_returns(tmp_path / "resumed" / "acer" / "CartPole-v1_1")
    assert len(before) >= 20 and len(after) >= 4
    first, last = before[:10].mean(), before[-10:].mean()
    assert last > 3 * first  # it had learned before the kill
    # the resumed agent starts where the killed one was, not where a new one starts
    assert after[:4].mean() > max(0.5 * last, 3 * first), (first, last, after[:10])

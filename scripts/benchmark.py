#!/usr/bin/env python
"""
Benchmark ACER against Stable-Baselines3 peers with RL Zoo tuned hyperparameters, in one command.

Sample efficiency (JSONL of runs, ``table.md``, one learning-curve PNG per env)::

    python scripts/benchmark.py --envs CartPole-v1 Pendulum-v1 --algos acer ppo a2c dqn sac \
        --seeds 0 1 2 --timesteps 100000 --out benchmark_results/

Every run is the run of a ``scripts/train.py`` command line (recorded as ``zoo_command``): its envs and model are
built by the zoo's own experiment manager (``sb3_acer.zoo.experiment_manager``) and trained by its ``learn``, so a
benchmark number is a number of what ``scripts/train.py`` trains. Peers read their hyperparameters from the installed
``rl_zoo3`` package (``hyperparams/{algo}.yml``), ACER from this repository's ``hyperparams/acer.yml`` (same zoo
format). Every (env, algo, seed) run uses the same budget and seed, in a fresh worker process (``--workers``) with one
torch thread. Pairs without a zoo entry or with an incompatible action space (DQN on Box, SAC on Discrete) are skipped.

Throughput (ACER ``replay_ratio=4`` against A2C, CartPole-v1 or ``--envs Pendulum-v1``, 8 envs, ``n_steps=20``)::

    python scripts/benchmark.py --throughput --timesteps 50000 --out benchmark_results/

Atari 100k (the five games, 100k steps, 30 full-game evaluations; human-normalised scores, mean / median / IQM with
bootstrap CIs in ``atari100k.md``)::

    python scripts/benchmark.py --protocol atari100k --seeds 0 1 2 --workers 1 --out runs/atari100k/

Tables and plots again from runs already made (say seeds run on different machines), without training::

    python scripts/benchmark.py --envs HalfCheetah-v5 --algos acer ppo --from-jsonl seed0/runs.jsonl seed1/runs.jsonl

Trained models kept (``--save-models DIR``, without their replay buffers) and evaluated again later, for example with
more episodes or with actions sampled from the policy, on the evaluation env of their run::

    python scripts/benchmark.py --protocol atari100k --envs PongNoFrameskip-v4 --algos acer --seeds 0 --save-models runs/models
    python scripts/benchmark.py --evaluate-models runs/models/PongNoFrameskip-v4_acer_seed0 --stochastic-eval --out runs/reeval
"""

import argparse
import contextlib
import copy
import dataclasses
import importlib.util
import io
import json
import multiprocessing as mp
import os
import pickle
import resource
import shlex
import shutil
import sys
import tempfile
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import rl_zoo3
import rl_zoo3.import_envs  # registers the zoo extra envs
import torch as th
import yaml
from gymnasium import spaces
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.utils import ALGOS
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecNormalize, unwrap_vec_normalize
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
for folder in (ROOT, Path(__file__).resolve().parent):  # a checkout works without installing the package
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))

from benchmark_report import plot_env, report, steps_to_threshold  # noqa: E402
from benchmark_throughput import throughput  # noqa: E402

from sb3_acer import ACER  # noqa: E402
from sb3_acer.zoo import experiment_manager  # noqa: E402

DEFAULT_THRESHOLDS = {
    "CartPole-v1": 475.0,
    "Pendulum-v1": -250.0,
    "Acrobot-v1": -100.0,
    "LunarLander-v3": 200.0,
    "CartPoleNoVel-v1": 475.0,
    "PendulumNoVel-v1": -250.0,
}
DISCRETE_ONLY, BOX_ONLY = {"dqn", "qrdqn"}, {"sac", "td3", "ddpg", "tqc", "crossq"}
EVAL_SEED_OFFSET = 10_000  # the evaluation env's seed: the run's seed + this
DIAGNOSTIC_BINS = 20  # parts of a run over which the train/ diagnostics are averaged in its record


@dataclass
class RunSpec:
    """One (env, algo, seed) run."""

    env_id: str
    algo: str
    seed: int
    timesteps: int
    threshold: float | None
    eval_episodes: int
    device: str
    acer_yml: str
    env_kwargs: str | None = None  # the zoo's --env-kwargs (and --eval-env-kwargs), e.g. "max_num_frames_per_episode:108000"
    peer_yml: str | None = None  # a peer's hyperparameter file in place of the installed zoo's (--peer-yml)
    stochastic_eval: bool = False  # also evaluate with actions sampled from the policy (--stochastic-eval)
    save_dir: str | None = None  # keep the trained model under this folder (--save-models)


# ---------------------------------------------------------------------- hyperparameters


def yaml_path(algo: str, acer_yml: str, peer_yml: str | None = None) -> Path:
    """
    The zoo-format YAML an algorithm reads its hyperparameters from.

    :param algo: the algorithm
    :param acer_yml: ACER's file (``--acer-yml``)
    :param peer_yml: a peer's own file (``--peer-yml``); None: the installed zoo's ``hyperparams/{algo}.yml``
    :return: the file
    """
    if algo == "acer":
        return Path(acer_yml)
    return Path(peer_yml) if peer_yml is not None else Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"


def _entry_key(algo: str, env_id: str, entries: dict[str, Any]) -> str | None:
    """The key of ``env_id``'s entry: itself, ``atari`` for an ALE game, a peer's ``-v4`` entry for a ``-v5`` env."""
    if env_id in entries:
        return env_id
    if ExperimentManager.is_atari(env_id) and "atari" in entries:
        return "atari"
    previous = env_id[:-1] + str(int(env_id[-1]) - 1) if env_id[-2:] == "v5" else None
    if algo != "acer" and previous in entries:
        return previous  # rl-zoo3 2.9 tunes MuJoCo peers on -v4 only: same tasks, used for the -v5 envs
    return None


def raw_hyperparams(algo: str, env_id: str, acer_yml: str, peer_yml: str | None = None) -> dict[str, Any] | None:
    """The YAML entry of ``env_id`` (see :func:`_entry_key`) as written, or None if missing."""
    path = yaml_path(algo, acer_yml, peer_yml)
    if not path.exists():
        return None
    entries = yaml.safe_load(path.read_text()) or {}
    key = _entry_key(algo, env_id, entries)
    return None if key is None else dict(entries[key])


def incompatibility(algo: str, env_id: str) -> str | None:
    """Why ``algo`` cannot run on ``env_id``'s action space, or None."""
    needed = spaces.Discrete if algo in DISCRETE_ONLY else spaces.Box if algo in BOX_ONLY else None
    action_space = gym.make(env_id).action_space
    if needed is not None and not isinstance(action_space, needed):
        return f"{algo} needs {needed.__name__} actions, {env_id} has {type(action_space).__name__}"
    return None


# ---------------------------------------------------------------------- the zoo's envs and model


def zoo_command(spec: RunSpec, conf_file: str | Path | None = None) -> list[str]:
    """
    The ``scripts/train.py`` command line of a run (without ``-f``): no intermediate evaluation, quiet.

    :param spec: the run
    :param conf_file: the hyperparameter file (None: ACER's ``--acer-yml``, the installed zoo's file for a peer)
    :return: the zoo arguments
    """
    command = ["--algo", spec.algo, "--env", spec.env_id, "-n", str(spec.timesteps), "--seed", str(spec.seed)]
    command += ["--device", spec.device, "--eval-freq", "-1", "--verbose", "0"]
    if spec.env_kwargs:
        command += ["--env-kwargs", spec.env_kwargs, "--eval-env-kwargs", spec.env_kwargs]
    if conf_file is None and spec.algo == "acer":
        conf_file = spec.acer_yml
    return command + ([] if conf_file is None else ["--conf-file", str(conf_file)])


def _conf_file(spec: RunSpec, folder: Path) -> Path | None:
    """
    The hyperparameter file of a run: None where the zoo finds the entry itself; a peer's ``--peer-yml``; for a peer's
    ``-v4`` entry of a ``-v5`` env (which the zoo would not take), a file in ``folder`` with that entry under the ``-v5``
    name.
    """
    path = yaml_path(spec.algo, spec.acer_yml, spec.peer_yml)
    entries = yaml.safe_load(path.read_text()) or {}
    key = _entry_key(spec.algo, spec.env_id, entries)
    if key is None or key in (spec.env_id, "atari"):
        return None if spec.peer_yml is None else Path(spec.peer_yml)  # (None for ACER: it has --acer-yml)
    conf_file = folder / f"{spec.algo}.yml"
    conf_file.write_text(yaml.safe_dump({spec.env_id: entries[key]}))
    return conf_file


def build(spec: RunSpec, log_folder: Path) -> tuple[ExperimentManager, BaseAlgorithm, list[str]]:
    """
    The zoo's experiment manager and model of a run: those ``scripts/train.py <zoo command> -f log_folder`` trains.

    :param spec: the run
    :param log_folder: the zoo's ``-f`` (the run's Monitor files and ``config.yml`` go there)
    :return: the manager, the model (its envs created, not trained) and the zoo command (without ``-f``)
    """
    command = zoo_command(spec, _conf_file(spec, log_folder))
    with contextlib.redirect_stdout(io.StringIO()):  # the zoo prints its settings whatever --verbose says
        manager = experiment_manager([*command, "-f", str(log_folder)])
        result = manager.setup_experiment()
    assert result is not None  # not tuning
    return manager, result[0], command


class CurveCallback(BaseCallback):
    """Record every finished training episode's return with ``num_timesteps`` (from Monitor's ``info["episode"]``)."""

    def __init__(self) -> None:
        super().__init__()
        self.steps: list[int] = []
        self.returns: list[float] = []

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            if "episode" in info:
                self.steps.append(int(self.num_timesteps))
                self.returns.append(float(info["episode"]["r"]))
        return True


class DiagnosticsCallback(BaseCallback):
    """
    Record the ``train/`` values the algorithm logged in each ``train()`` call (ACER: ``DIAGNOSTICS``, such as
    ``trust_region_active``), read from the logger at the first step after the call, before any dump clears them.
    """

    def __init__(self) -> None:
        super().__init__()
        self.steps: list[int] = []
        self.values: dict[str, list[float]] = {}
        self._n_updates = 0

    def _on_step(self) -> bool:
        n_updates = int(getattr(self.model, "_n_updates", 0))
        if n_updates != self._n_updates:
            self._n_updates = n_updates
            self.steps.append(int(self.num_timesteps))
            for key, value in self.logger.name_to_value.items():
                if key.startswith("train/") and isinstance(value, (int, float, np.floating)):
                    self.values.setdefault(key[len("train/") :], []).append(float(value))
        return True


def summarise_diagnostics(values: dict[str, list[float]], bins: int = DIAGNOSTIC_BINS) -> dict[str, dict[str, Any]]:
    """
    Per ``train/`` key: mean over the ``train()`` calls, mean over the last tenth of them, the share of calls with a
    non-zero value (how often, e.g., the trust region bound at all) and the means of ``bins`` equal parts of the run.

    :param values: the value of every ``train()`` call, per key (``DiagnosticsCallback.values``)
    :param bins: parts of the run
    :return: ``{key: {"mean", "final", "nonzero", "binned"}}``
    """
    summary = {}
    for key, series in values.items():
        array = np.asarray(series, dtype=float)
        if array.size == 0:
            continue
        tail = array[-max(1, array.size // 10) :]
        parts = np.array_split(array, min(bins, array.size))
        summary[key] = {
            "mean": float(array.mean()),
            "final": float(tail.mean()),
            "nonzero": float(np.mean(array != 0.0)),
            "binned": [round(float(part.mean()), 6) for part in parts],
        }
    return summary


def evaluate(
    model: BaseAlgorithm,
    manager: ExperimentManager,
    spec: RunSpec,
    deterministic: bool = True,
    train_norm: VecNormalize | None = None,
) -> tuple[float, float]:
    """
    Evaluation on a separate env made by the zoo (its wrappers; ``VecNormalize`` frozen, with the observation
    statistics of training), seeded with the run's seed + ``EVAL_SEED_OFFSET``.

    :param deterministic: act with the policy's mode (the greedy action), else sample from the policy
    :param train_norm: the training envs' ``VecNormalize`` (default: the model's)
    :return: the mean and std of the episode returns
    """
    with contextlib.redirect_stdout(io.StringIO()):
        eval_env = manager.create_envs(1, eval_env=True)
    eval_env.seed(spec.seed + EVAL_SEED_OFFSET)
    train_norm = train_norm or model.get_vec_normalize_env()
    eval_norm = unwrap_vec_normalize(eval_env)
    if train_norm is not None and eval_norm is not None:
        eval_norm.obs_rms = copy.deepcopy(train_norm.obs_rms)
    mean, std = evaluate_policy(model, eval_env, n_eval_episodes=spec.eval_episodes, deterministic=deterministic)
    eval_env.close()
    assert isinstance(mean, float) and isinstance(std, float)  # not return_episode_rewards
    return float(mean), float(std)


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Train and evaluate one run (the worker's entry point); failures come back as a record with ``error``."""
    th.set_num_threads(1)
    record: dict[str, Any] = {"env": spec.env_id, "algo": spec.algo, "seed": spec.seed, "device": spec.device}
    try:
        raw = raw_hyperparams(spec.algo, spec.env_id, spec.acer_yml, spec.peer_yml)
        assert raw is not None, f"no hyperparameters for {spec.env_id} in {yaml_path(spec.algo, spec.acer_yml, spec.peer_yml)}"
        with tempfile.TemporaryDirectory(prefix="benchmark-") as log_folder:
            manager, model, command = build(spec, Path(log_folder))
            curve, diagnostics = CurveCallback(), DiagnosticsCallback()
            manager.callbacks += [curve, diagnostics]
            start = time.perf_counter()
            manager.learn(model)  # model.learn(n_timesteps, callback=the zoo's callbacks), then the env is closed
            wall = time.perf_counter() - start
            eval_mean, eval_std = evaluate(model, manager, spec)
            if spec.stochastic_eval:
                record["eval_stochastic_mean"], record["eval_stochastic_std"] = evaluate(
                    model, manager, spec, deterministic=False
                )
        record.update(
            device=str(model.device),
            timesteps=int(model.num_timesteps),
            budget=spec.timesteps,
            n_envs=manager.n_envs,
            hyperparams=raw,
            zoo_command="python scripts/train.py " + shlex.join(command),
            eval_episodes=spec.eval_episodes,
            eval_mean=eval_mean,
            eval_std=eval_std,
            threshold=spec.threshold,
            steps_to_threshold=steps_to_threshold(curve.steps, curve.returns, spec.threshold),
            wall_s=wall,
            steps_per_s=model.num_timesteps / wall,
            peak_mem_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            curve_steps=curve.steps,
            curve_returns=[round(r, 4) for r in curve.returns],
            train_diagnostics=summarise_diagnostics(diagnostics.values),
        )
        if spec.save_dir is not None:
            record["model_dir"] = str(save_model(model, spec))
    except Exception as error:  # a failed run must not stop the others
        record["error"] = f"{type(error).__name__}: {error}\n{traceback.format_exc(limit=3)}"
    return record


def save_model(model: BaseAlgorithm, spec: RunSpec) -> Path:
    """
    Keep a trained run for later evaluations (:func:`evaluate_saved`): ``model.zip`` (SB3's ``save``, without the
    replay buffer), ``vecnormalize.pkl`` where the envs were normalised, a copy of the hyperparameter file the run read
    (``<algo>.yml``; a peer's from the installed zoo is not copied) and ``spec.json``, the run as it was given.

    :param model: the trained model
    :param spec: its run
    :return: the folder, ``<save_dir>/<env>_<algo>_seed<seed>``
    """
    assert spec.save_dir is not None
    folder = Path(spec.save_dir) / f"{spec.env_id}_{spec.algo}_seed{spec.seed}"
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "model.zip")
    norm = model.get_vec_normalize_env()
    if norm is not None:
        norm.save(str(folder / "vecnormalize.pkl"))
    own_file = spec.acer_yml if spec.algo == "acer" else spec.peer_yml
    if own_file is not None:
        shutil.copyfile(own_file, _kept_hyperparams(folder, spec.algo))
    (folder / "spec.json").write_text(
        json.dumps(dataclasses.asdict(dataclasses.replace(spec, save_dir=None)), indent=2) + "\n"
    )
    return folder


def _kept_hyperparams(folder: Path, algo: str) -> Path:
    """The copy of a kept run's hyperparameter file (ACER's ``--acer-yml``, a peer's ``--peer-yml``) in its folder."""
    return folder / f"{algo}.yml"


def evaluate_saved(folder: Path, eval_episodes: int | None, stochastic_eval: bool, device: str) -> dict[str, Any]:
    """
    Evaluate a model kept by ``--save-models`` again, on the evaluation env of its run (:func:`evaluate`: the same
    wrappers, the run's seed + ``EVAL_SEED_OFFSET``, ``VecNormalize`` statistics of training).

    :param folder: the model's folder (:func:`save_model`)
    :param eval_episodes: episodes (None: the run's own number)
    :param stochastic_eval: also evaluate with actions sampled from the policy
    :param device: torch device of the loaded model
    :return: a record: env, algo, seed, ``eval_episodes``, ``eval_mean`` / ``eval_std`` (greedy) and, with
        ``stochastic_eval``, ``eval_stochastic_mean`` / ``eval_stochastic_std``
    """
    spec_path = folder / "spec.json"
    if not spec_path.is_file():
        raise ValueError(f"{str(folder)!r} has no spec.json: not a folder written by --save-models")
    spec = RunSpec(**json.loads(spec_path.read_text()))
    # the hyperparameter file kept beside the model (save_model), wherever the folder has been moved since
    kept = str(_kept_hyperparams(folder, spec.algo))
    spec = dataclasses.replace(
        spec,
        eval_episodes=eval_episodes or spec.eval_episodes,
        device=device,
        acer_yml=kept if spec.algo == "acer" else spec.acer_yml,
        peer_yml=kept if spec.algo != "acer" and spec.peer_yml is not None else spec.peer_yml,
    )
    th.set_num_threads(1)
    model = (ACER if spec.algo == "acer" else ALGOS[spec.algo]).load(folder / "model.zip", device=device)
    norm_path = folder / "vecnormalize.pkl"
    train_norm: VecNormalize | None = None
    if norm_path.is_file():  # only its statistics are used: no venv to attach
        with norm_path.open("rb") as file:
            train_norm = pickle.load(file)
    record: dict[str, Any] = {"env": spec.env_id, "algo": spec.algo, "seed": spec.seed, "model_dir": str(folder)}
    record["eval_episodes"] = spec.eval_episodes
    with tempfile.TemporaryDirectory(prefix="benchmark-eval-") as log_folder:
        manager, _, _ = build(spec, Path(log_folder))
        record["eval_mean"], record["eval_std"] = evaluate(model, manager, spec, train_norm=train_norm)
        if stochastic_eval:
            record["eval_stochastic_mean"], record["eval_stochastic_std"] = evaluate(
                model, manager, spec, deterministic=False, train_norm=train_norm
            )
    return record


# ---------------------------------------------------------------------- planning and running


def threshold_for(env_id: str, overrides: dict[str, float]) -> float | None:
    """``--threshold`` override, else the default table, else the env spec's ``reward_threshold``."""
    return overrides.get(env_id, DEFAULT_THRESHOLDS.get(env_id, gym.spec(env_id).reward_threshold))


def budget_for(env_id: str, args: argparse.Namespace) -> int:
    """``--timesteps``, else ACER's YAML ``n_timesteps`` for the env."""
    if args.timesteps is not None:
        return int(args.timesteps)
    raw = raw_hyperparams("acer", env_id, args.acer_yml)
    if raw is None or "n_timesteps" not in raw:
        sys.exit(f"{env_id} has no n_timesteps in {args.acer_yml}: pass --timesteps")
    return int(float(raw["n_timesteps"]))


def plan_runs(args: argparse.Namespace) -> list[RunSpec]:
    """Every compatible (env, algo, seed) with tuned hyperparameters; prints what is skipped and why."""
    overrides = dict(_parse_threshold(text) for text in args.threshold)
    specs = []
    for env_id in args.envs:
        budget = budget_for(env_id, args)
        for algo in args.algos:
            reason = incompatibility(algo, env_id)
            peer_yml = args.peer_yml.get(algo)
            if reason is None and raw_hyperparams(algo, env_id, args.acer_yml, peer_yml) is None:
                reason = f"no {env_id} entry in {yaml_path(algo, args.acer_yml, peer_yml)}"
            if reason is not None:
                print(f"skip {env_id} {algo}: {reason}")
                continue
            threshold = threshold_for(env_id, overrides)
            env_kwargs = args.env_kwargs if ExperimentManager.is_atari(env_id) else None
            specs += [
                RunSpec(
                    env_id,
                    algo,
                    seed,
                    budget,
                    threshold,
                    args.eval_episodes,
                    args.device,
                    args.acer_yml,
                    env_kwargs,
                    peer_yml,
                    args.stochastic_eval,
                    None if args.save_models is None else str(args.save_models),
                )
                for seed in args.seeds
            ]
    return specs


def _result_line(record: dict[str, Any]) -> str:
    """One line per finished run for the progress display."""
    head = f"{record['env']:<16} {record['algo']:<5} seed {record['seed']}"
    if "error" in record:
        return f"{head}  FAILED {record['error'].splitlines()[0]}"
    reached = record["steps_to_threshold"]
    return (
        f"{head}  eval {record['eval_mean']:9.2f} ± {record['eval_std']:7.2f}  "
        f"to-threshold {reached if reached is not None else 'not reached':>11}  "
        f"{record['wall_s']:7.1f} s  {record['steps_per_s']:7.0f} steps/s  {record['peak_mem_mb']:6.0f} MB"
    )


def run_all(specs: list[RunSpec], workers: int, jsonl: Path) -> list[dict[str, Any]]:
    """Run the specs over worker processes (a fresh process per run), appending each record to ``jsonl``."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    per_run: dict[str, Any] = {"max_tasks_per_child": 1} if sys.version_info >= (3, 11) else {}
    records = []
    with (
        ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), **per_run) as pool,
        jsonl.open("w") as sink,
        tqdm(total=len(specs), desc="runs", unit="run") as bar,
    ):
        futures = [pool.submit(run_one, spec) for spec in specs]
        for future in as_completed(futures):
            record = future.result()
            sink.write(json.dumps(record) + "\n")
            sink.flush()
            records.append(record)
            tqdm.write(_result_line(record))
            bar.update(1)
    return records


# ---------------------------------------------------------------------- command line


def _parse_threshold(text: str) -> tuple[str, float]:
    """``ENV=VALUE`` -> (ENV, VALUE)."""
    env_id, _, value = text.partition("=")
    if not value:
        raise argparse.ArgumentTypeError(f"--threshold expects ENV=VALUE, got {text!r}")
    return env_id, float(value)


def load_records(args: argparse.Namespace) -> list[dict[str, Any]]:
    """
    The runs of ``--from-jsonl`` files that match ``--envs``, ``--algos`` and ``--seeds`` (each, when not given: all).
    Fills unset ``args.envs`` and ``args.algos`` in order of appearance, ACER first.

    :param args: the parsed command line
    :return: the matching run records
    """
    records = [json.loads(line) for path in args.from_jsonl for line in path.read_text().splitlines() if line.strip()]
    records = [
        r
        for r in records
        if (args.envs is None or r["env"] in args.envs)
        and (args.algos is None or r["algo"] in args.algos)
        and (args.seeds is None or r["seed"] in args.seeds)
    ]
    if not records:
        files = ", ".join(str(path) for path in args.from_jsonl)
        raise ValueError(f"--from-jsonl: no run with --envs {args.envs} --algos {args.algos} --seeds {args.seeds} in {files}")
    keys = [(r["env"], r["algo"], r["seed"]) for r in records]
    repeated = sorted({key for key in keys if keys.count(key) > 1})
    if repeated:
        raise ValueError(f"--from-jsonl: (env, algo, seed) {repeated[0]} appears more than once; it would count twice")
    args.envs = args.envs or list(dict.fromkeys(r["env"] for r in records))
    args.algos = args.algos or sorted(dict.fromkeys(r["algo"] for r in records), key=lambda algo: algo != "acer")
    return records


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=None, help="default: CartPole-v1 (--from-jsonl: every env in the files)")
    parser.add_argument(
        "--algos", nargs="+", default=None, choices=["acer", *ALGOS], help="default: acer ppo a2c (--from-jsonl: all)"
    )
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="default: 0 1 2 (--from-jsonl: all)")
    parser.add_argument("--timesteps", type=int, default=None, help="budget per run (default: ACER YAML n_timesteps)")
    parser.add_argument("--eval-episodes", type=int, default=None, help="default: 10 (--protocol atari100k: 30)")
    parser.add_argument(
        "--stochastic-eval",
        action="store_true",
        help="after the deterministic evaluation, a second one with actions sampled from the policy "
        "(recorded as eval_stochastic_mean / eval_stochastic_std; the scores stay the deterministic ones)",
    )
    parser.add_argument(
        "--save-models",
        type=Path,
        default=None,
        metavar="DIR",
        help="keep each trained model (without its replay buffer) in DIR/<env>_<algo>_seed<seed>/, for --evaluate-models",
    )
    parser.add_argument(
        "--evaluate-models",
        nargs="+",
        type=Path,
        default=[],
        metavar="MODEL_DIR",
        help="no training: evaluate models kept by --save-models again (--eval-episodes, --stochastic-eval), "
        "writing evaluations.jsonl",
    )
    parser.add_argument(
        "--protocol",
        choices=["atari100k"],
        default=None,
        help="atari100k: the five Atari 100k games, 100k steps, 30 full-game evaluations of at most 108k frames, "
        "ACER from hyperparams/acer_atari100k.yml, peers PPO (the zoo's atari entry) and DQN "
        "(hyperparams/dqn_atari100k.yml); writes atari100k.md (scripts/atari100k.py)",
    )
    parser.add_argument("--threshold", action="append", default=[], metavar="ENV=VALUE", help="override a return threshold")
    parser.add_argument("--workers", type=int, default=2, help="parallel runs (processes)")
    parser.add_argument(
        "--device", default="auto", help="torch device of every algorithm, kept uniform (A2C/PPO are usually faster on cpu)"
    )
    parser.add_argument("--acer-yml", default=str(ROOT / "hyperparams" / "acer.yml"))
    parser.add_argument(
        "--peer-yml",
        action="append",
        default=[],
        metavar="ALGO=PATH",
        help="a peer's zoo-format hyperparameter file in place of the installed zoo's (repeatable)",
    )
    parser.add_argument("--out", type=Path, default=Path("benchmark_results"))
    parser.add_argument(
        "--throughput",
        action="store_true",
        help="ACER vs A2C training steps/s (on the first of --envs, CartPole-v1 by default) instead",
    )
    parser.add_argument("--repeats", type=int, default=3, help="--throughput: alternating ACER/A2C pairs (median)")
    parser.add_argument(
        "--from-jsonl", nargs="+", type=Path, default=[], metavar="JSONL", help="no training: tables and plots from these runs"
    )
    args = parser.parse_args(argv)
    for path in args.from_jsonl:
        if not path.is_file():
            parser.error(f"--from-jsonl: no such file {str(path)!r}")
    for path in args.evaluate_models:
        if not (path / "spec.json").is_file():
            parser.error(f"--evaluate-models: {str(path)!r} is not a folder written by --save-models (no spec.json)")
    args.requested_eval_episodes = args.eval_episodes  # --evaluate-models: None plays each run's own number
    args.peer_yml = dict(_parse_peer_yml(text, parser) for text in args.peer_yml)
    args.env_kwargs = None
    if args.protocol == "atari100k":
        args.peer_yml.setdefault("dqn", str(ROOT / "hyperparams" / "dqn_atari100k.yml"))
        args.envs = args.envs or list(_atari100k().ENV_IDS)
        args.algos = args.algos or ["acer", "ppo", "dqn"]
        args.timesteps = args.timesteps or _atari100k().BUDGET
        args.eval_episodes = args.eval_episodes or _atari100k().EVAL_EPISODES
        if args.acer_yml == str(ROOT / "hyperparams" / "acer.yml"):
            args.acer_yml = str(ROOT / "hyperparams" / "acer_atari100k.yml")
        args.env_kwargs = f"max_num_frames_per_episode:{_atari100k().MAX_EPISODE_FRAMES}"
    args.eval_episodes = args.eval_episodes or 10
    if not args.from_jsonl:
        args.envs = args.envs or ["CartPole-v1"]
        args.algos = args.algos or ["acer", "ppo", "a2c"]
        args.seeds = [0, 1, 2] if args.seeds is None else args.seeds
    for text in args.threshold:
        _parse_threshold(text)
    return args


def _parse_peer_yml(text: str, parser: argparse.ArgumentParser) -> tuple[str, str]:
    """``ALGO=PATH`` of ``--peer-yml``, checked: a peer (not ACER, which has ``--acer-yml``) and an existing file."""
    algo, sep, path = text.partition("=")
    peers = [name for name in ALGOS if name != "acer"]  # sb3_acer.zoo adds ACER to the zoo's ALGOS
    if not sep or algo not in peers:
        parser.error(f"--peer-yml {text!r}: expected ALGO=PATH with ALGO one of {', '.join(peers)}")
    if not Path(path).is_file():
        parser.error(f"--peer-yml {text!r}: no such file {path!r}")
    return algo, path


def _atari100k() -> Any:
    """``scripts/atari100k.py`` (the protocol's constants and scores), loaded from beside this file."""
    spec = importlib.util.spec_from_file_location("atari100k", Path(__file__).with_name("atari100k.py"))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and write ``runs.jsonl``, ``table.md`` and ``curves_<env>.png`` (or ``throughput.json``)."""
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.throughput:
        result = throughput(args)
        (args.out / "throughput.json").write_text(json.dumps(result, indent=2) + "\n")
        print(json.dumps({k: v for k, v in result.items() if k != "runs"}, indent=2))
        print(
            f"training env steps/s (median of {args.repeats}): ACER {result['acer_steps_per_s']:.0f}, "
            f"A2C {result['a2c_steps_per_s']:.0f}, ratio ACER/A2C {result['ratio_acer_over_a2c']:.2f}"
            + (
                f"; PPO {result['ppo_steps_per_s']:.0f}, ACER/PPO {result['ratio_acer_over_ppo']:.2f}"
                if "ppo_steps_per_s" in result
                else ""
            )
        )
        return
    if args.evaluate_models:
        with (args.out / "evaluations.jsonl").open("w") as sink:
            for folder in args.evaluate_models:
                record = evaluate_saved(folder, args.requested_eval_episodes, args.stochastic_eval, args.device)
                sink.write(json.dumps(record) + "\n")
                print(json.dumps(record))
        print(f"wrote {args.out / 'evaluations.jsonl'}")
        return
    if args.from_jsonl:
        records = load_records(args)
        (args.out / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    else:
        records = run_all(plan_runs(args), args.workers, args.out / "runs.jsonl")
    table = report(records, args)
    (args.out / "table.md").write_text(table)
    print("\n" + table)
    for env_id in args.envs:
        runs = [r for r in records if r["env"] == env_id and "error" not in r]
        if runs:
            plot_env(env_id, runs, args.algos, args.out / f"curves_{env_id}.png")
    if args.protocol == "atari100k":
        scores = _atari100k().report([r for r in records if "error" not in r])
        (args.out / "atari100k.md").write_text(scores)
        print("\n" + scores)
    print(f"wrote {args.out / 'runs.jsonl'}, {args.out / 'table.md'} and the curves_<env>.png plots")


if __name__ == "__main__":
    main()

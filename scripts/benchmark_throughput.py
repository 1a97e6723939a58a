"""
``scripts/benchmark.py --throughput``: training env steps/s of ACER against A2C (and PPO on an ALE game) with the
throughput settings, in alternating rounds, as medians and ratios; ``throughput_model`` is also the model that
``scripts/profile_update.py`` profiles.
"""

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_atari_env, make_vec_env
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # a checkout works without installing the package

from sb3_acer import ACER  # noqa: E402


def throughput_model(algo: str, env_id: str, seed: int, device: str) -> BaseAlgorithm:
    """
    A fresh model with the throughput settings: 8 envs; ACER ``n_steps=20``, ``replay_ratio=4``, ``replay_start=0``;
    A2C ``n_steps=20``. An ALE game runs with SB3's ``AtariWrapper``, 4 stacked frames and ``CnnPolicy``; PPO (Atari
    only) with the zoo's Atari rollout and epochs (``n_steps=128``, 4 epochs of batch 256).

    :param algo: ``acer``, ``a2c`` or ``ppo``
    :param env_id: Gymnasium id
    :param seed: seed of the envs and the model
    :param device: torch device
    :return: the model
    """
    env: VecEnv
    if algo not in ("acer", "a2c", "ppo"):
        raise ValueError(f"throughput runs ACER, A2C and PPO, got algo={algo!r}")
    if ExperimentManager.is_atari(env_id):
        env = VecFrameStack(make_atari_env(env_id, n_envs=8, seed=seed), n_stack=4)
        policy = "CnnPolicy"
    else:
        env, policy = make_vec_env(env_id, n_envs=8, seed=seed), "MlpPolicy"
    if algo == "acer":
        model: BaseAlgorithm = ACER(policy, env, n_steps=20, replay_ratio=4.0, replay_start=0, seed=seed, device=device)
    elif algo == "ppo":
        model = PPO(policy, env, n_steps=128, n_epochs=4, batch_size=256, seed=seed, device=device)
    else:
        model = A2C(policy, env, n_steps=20, seed=seed, device=device)
    return model


def _steps_per_s(algo: str, timesteps: int, seed: int, device: str, env_id: str = "CartPole-v1") -> dict[str, Any]:
    """
    Wall time, env steps/s (per wall-clock second and per second of this process's CPU time, which other jobs on a
    shared machine disturb far less) and updates of one fresh :func:`throughput_model`'s ``learn()`` (construction
    not timed).
    """
    model = throughput_model(algo, env_id, seed, device)
    start, cpu_start = time.perf_counter(), time.process_time()
    model.learn(timesteps)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return {
        "wall_s": wall,
        "steps_per_s": model.num_timesteps / wall,
        "cpu_s": cpu,
        "cpu_steps_per_s": model.num_timesteps / cpu,
        "n_updates": model._n_updates,
        "device": str(model.device),
        "policy": type(model.policy).__name__,
    }


def throughput(args: argparse.Namespace) -> dict[str, Any]:
    """
    Training env steps/s of ACER (``replay_ratio=4``, ``replay_start=0``) and A2C on the first of ``--envs``
    (CartPole-v1; Pendulum-v1 for the continuous update; an ALE game for the CNN update, with PPO too), 8 envs,
    ``n_steps=20``, one torch thread, in alternating rounds (``--repeats``); medians over the repeats, of the wall-clock
    steps/s and of the steps per second of CPU time (the steadier of the two where other jobs share the CPU).
    """
    th.set_num_threads(1)
    timesteps = int(args.timesteps or 50_000)
    env_id = args.envs[0] if args.envs else "CartPole-v1"
    runs: dict[str, list[dict[str, Any]]] = {
        "a2c": [],
        "acer": [],
        **({"ppo": []} if ExperimentManager.is_atari(env_id) else {}),
    }
    for repeat in range(args.repeats):
        for algo in runs:
            runs[algo].append(_steps_per_s(algo, timesteps, repeat, args.device, env_id))
            run = runs[algo][-1]
            print(
                f"throughput {algo:<4} repeat {repeat}: {run['steps_per_s']:.0f} steps/s, "
                f"{run['cpu_steps_per_s']:.0f} per CPU second"
            )
    return {
        "env": env_id,
        "n_envs": 8,
        "n_steps": 20,
        "acer_replay_ratio": 4.0,
        "acer_replay_start": 0,
        "timesteps": timesteps,
        "device": runs["acer"][0]["device"],
        "torch_threads": th.get_num_threads(),
        "runs": runs,
        **_medians_and_ratios(runs, "steps_per_s", ratio_prefix=""),
        **_medians_and_ratios(runs, "cpu_steps_per_s", ratio_prefix="cpu_"),
    }


def _medians_and_ratios(runs: dict[str, list[dict[str, Any]]], key: str, ratio_prefix: str) -> dict[str, float]:
    """
    ``{algo}_{key}``: the median of ``key`` over each algorithm's runs, and ``{ratio_prefix}ratio_acer_over_{peer}``:
    ACER's median over each peer's.
    """
    median = {algo: float(np.median([run[key] for run in group])) for algo, group in runs.items()}
    peers = [algo for algo in runs if algo != "acer"]
    return {
        **{f"{algo}_{key}": value for algo, value in median.items()},
        **{f"{ratio_prefix}ratio_acer_over_{algo}": median["acer"] / median[algo] for algo in peers},
    }

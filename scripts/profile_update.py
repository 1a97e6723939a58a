"""
Where ACER's training time goes: torch's profiler over ``learn()`` with the throughput settings of
``scripts/benchmark.py --throughput`` (``benchmark_throughput.throughput_model``: 8 envs, ``n_steps`` 20, ``replay_ratio`` 4,
``replay_start`` 0; one torch thread), as a table of the operators that take the most CPU time, each split by its
input shapes.

    python scripts/profile_update.py --env Pendulum-v1 --timesteps 4000
    python scripts/profile_update.py --env CartPole-v1 --rows 20

The first ``--warmup`` steps run before the profiler starts, so that the replay can be sampled from the first update.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import NamedTuple

import torch as th
from torch.profiler import ProfilerActivity, profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchmark_throughput import throughput_model


class OperatorTime(NamedTuple):
    """One row of the profile: an operator on inputs of one set of shapes."""

    name: str
    input_shapes: str
    calls: int
    self_cpu_ms: float
    share: float  # of the self CPU time of every operator in the profile


def profile_learn(env_id: str, timesteps: int, warmup: int, seed: int = 0) -> list[OperatorTime]:
    """
    Profile ``learn(timesteps)`` of an ACER model with the throughput settings, after ``warmup`` steps.

    :param env_id: Gymnasium id of a Discrete or Box env, or an ALE game (``CnnPolicy``)
    :param timesteps: steps profiled
    :param warmup: steps before the profiler starts
    :param seed: seed of the envs and the model
    :return: every operator and input-shape pair, the most self CPU time first
    """
    if timesteps <= 0 or warmup < 0:
        raise ValueError(f"timesteps must be positive and warmup at least 0, got timesteps={timesteps}, warmup={warmup}")
    th.set_num_threads(1)
    model = throughput_model("acer", env_id, seed, device="cpu")
    if warmup:
        model.learn(warmup)
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        model.learn(timesteps, reset_num_timesteps=warmup == 0)
    events = prof.key_averages(group_by_input_shape=True)
    total = sum(event.self_cpu_time_total for event in events) or 1.0
    rows = [
        OperatorTime(e.key, str(e.input_shapes), e.count, e.self_cpu_time_total / 1e3, e.self_cpu_time_total / total)
        for e in events
    ]
    return sorted(rows, key=lambda row: -row.self_cpu_ms)


def by_operator(rows: list[OperatorTime]) -> list[OperatorTime]:
    """
    :param rows: operator and input-shape pairs (:func:`profile_learn`)
    :return: one row per operator, over all its input shapes, the most self CPU time first
    """
    merged: dict[str, OperatorTime] = {}
    for row in rows:
        seen = merged.get(row.name, OperatorTime(row.name, "all", 0, 0.0, 0.0))
        merged[row.name] = OperatorTime(
            row.name, "all", seen.calls + row.calls, seen.self_cpu_ms + row.self_cpu_ms, seen.share + row.share
        )
    return sorted(merged.values(), key=lambda row: -row.self_cpu_ms)


def _print_table(title: str, rows: list[OperatorTime]) -> None:
    print(f"\n{title}\n\n| operator | input shapes | calls | self CPU ms | share |\n| --- | --- | --- | --- | --- |")
    for row in rows:
        print(f"| `{row.name}` | `{row.input_shapes}` | {row.calls} | {row.self_cpu_ms:.1f} | {row.share:.1%} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Pendulum-v1", help="Gymnasium id (Discrete or Box actions)")
    parser.add_argument("--timesteps", type=int, default=4000, help="steps profiled")
    parser.add_argument("--warmup", type=int, default=2000, help="steps run before the profiler starts")
    parser.add_argument("--rows", type=int, default=15, help="rows of the table")
    args = parser.parse_args()
    rows = profile_learn(args.env, args.timesteps, args.warmup)
    total = sum(row.self_cpu_ms for row in rows)
    print(f"{args.env}: {args.timesteps} steps profiled, {total:.0f} ms of operator self CPU time")
    _print_table("By operator", by_operator(rows)[: args.rows])
    _print_table("By operator and input shapes", rows[: args.rows])


if __name__ == "__main__":
    main()

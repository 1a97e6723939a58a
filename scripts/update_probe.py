"""
What each ACER update did: one JSON line per update (optimizer step), where the logger keeps only the mean of a
``train()`` call's updates.

Train with the probe (every ``scripts/train.py`` flag after ``--probe-out FILE``), then summarise the file::

    python scripts/update_probe.py --probe-out runs/probe.jsonl --algo acer --env BoxingNoFrameskip-v4 -n 20000 \
        --seed 1 --conf-file hyperparams/acer_atari100k.yml --env-kwargs max_num_frames_per_episode:108000
    python scripts/update_probe.py --summary runs/probe.jsonl

``scripts/benchmark.py --probe DIR`` records the same for each ACER run of a benchmark.

Each line holds the update's ``train/`` diagnostics (``sb3_acer.acer.DIAGNOSTICS``), ``timesteps``, ``update`` (1, 2, ...),
and what the trust region did to the update's ``N`` states, with ``g`` the gradient w.r.t. the statistics ``phi``
(for a Categorical, the logits), ``z`` the step that was taken on them and ``k_phi`` the KL gradient w.r.t. ``phi``:

- ``adjustment_max``: the largest ``||g - z||``;
- ``step_ratio_max``, ``step_ratio_p99``, ``step_ratio_above_2``: ``||z|| / ||g||`` (how much the projection changed
  the size of the step on ``phi``): the largest, the 99th percentile, and the share of states above 2;
- ``statistics_binds``: the share of states where ``k_phi . g > delta``, where ``trust_region_space="statistics"``
  binds (whatever the model's setting);
- ``probabilities_binds`` (Discrete): the share where ``k . (G / pi) > delta`` with ``k = -pi_avg / pi``, where
  ``trust_region_space="probabilities"`` binds;
- ``largest`` (Discrete, where ``adjustment_max`` > 1): that state's action, ``log pi``, ``log pi_avg``, ``log mu``,
  ``G`` (the gradient w.r.t. the log-probabilities), ``Q^ret`` and ``rho``.

The summary prints windows of ``--window`` steps and every jump of the policy away from its average: the runs of
updates with ``kl_to_average`` above ``--kl-jump``, one row per ``train()`` call they fall in.
"""

from __future__ import annotations

import argparse
import json
import runpy
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
import torch as th

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # a checkout works without installing the package

from sb3_acer import acer as acer_module  # noqa: E402
from sb3_acer.buffers import TrajectorySamples  # noqa: E402
from sb3_acer.distributions import CategoricalLogits  # noqa: E402
from sb3_acer.terms import UpdateTerms  # noqa: E402
from sb3_acer.trust_region import probability_coordinates  # noqa: E402

ACER = acer_module.ACER

#: ``adjustment_max`` above which the state's own values are recorded (``largest``)
LARGEST_ABOVE = 1.0


def trust_region_record(
    model: Any, g: th.Tensor, z: th.Tensor, terms: UpdateTerms, phi: th.Tensor, average_stats: th.Tensor, batch: Any
) -> dict[str, Any]:
    """
    What the trust region did to one update's states (the fields of the module docstring).

    :param model: the ACER model
    :param g: the gradients w.r.t. ``phi``, ``(N, p)``
    :param z: the steps taken on ``phi``, ``(N, p)``
    :param terms: the update's terms (``log_prob_grad`` for Discrete actions)
    :param phi: the statistics, ``(N, p)``
    :param average_stats: the average policy's statistics, ``(N, p)``
    :param batch: the update's ``TrajectorySamples``
    :return: the fields, JSON-serialisable
    """
    with th.no_grad():
        distribution = model.policy.distribution
        delta = model.trust_region_delta
        g64, z64 = g.double(), z.double()
        adjustment = (g64 - z64).norm(dim=-1)  # (N,)
        step_ratio = z64.norm(dim=-1) / g64.norm(dim=-1).clamp_min(1e-30)  # (N,)
        k_phi = distribution.kl_gradient(average_stats, phi).double()  # (N, p)
        record: dict[str, Any] = {
            "adjustment_max": float(adjustment.max()),
            "step_ratio_max": float(step_ratio.max()),
            "step_ratio_p99": float(step_ratio.quantile(0.99)),
            "step_ratio_above_2": float((step_ratio > 2).double().mean()),
            "statistics_binds": float(((k_phi * g64).sum(dim=-1) > delta).double().mean()),
        }
        if isinstance(distribution, CategoricalLogits) and terms.log_prob_grad is not None:
            log_pi, log_pi_avg = distribution.log_probs(phi).double(), distribution.log_probs(average_stats).double()
            # G: w.r.t. log pi as coordinates, of truncated + correction + ent_coef * entropy (as ACER projects it)
            log_prob_grad = (terms.log_prob_grad + model.ent_coef * distribution.entropy_log_prob_gradient(phi)).double()
            g_probs, k_probs = probability_coordinates(log_prob_grad, log_pi, log_pi_avg)  # G / pi, -pi_avg / pi
            record["probabilities_binds"] = float(((k_probs * g_probs).sum(dim=-1) > delta).double().mean())
            if record["adjustment_max"] > LARGEST_ABOVE:
                row = int(adjustment.argmax())
                n_actions = log_pi.shape[-1]
                behaviour = batch.behaviour_stats.reshape(-1, n_actions)  # (T, B, n) -> (T * B, n)
                record["largest"] = {
                    "action": int(batch.actions.reshape(-1)[row]),  # (T, B) -> (T * B,)
                    "log_pi": log_pi[row].tolist(),
                    "log_pi_avg": log_pi_avg[row].tolist(),
                    "log_mu": behaviour[row].double().tolist(),
                    "G": log_prob_grad[row].tolist(),
                    "q_ret": float(terms.q_ret[row]),
                    "rho": float(terms.ratio[row]),
                }
        return record


def install(path: Path) -> Callable[[], None]:
    """
    Make every ACER update in this process append its record to ``path`` (created, or appended to if it exists).

    :param path: the JSONL file
    :return: a function that removes the probe again (and closes the file)
    """
    if getattr(ACER, "_update_probe_installed", False):
        raise RuntimeError("the update probe is already installed in this process")
    path.parent.mkdir(parents=True, exist_ok=True)
    sink: list[IO[str]] = []
    count = [0]  # updates recorded
    update: Callable[..., np.ndarray] = ACER._update
    trust_region_step: Callable[..., tuple[th.Tensor, th.Tensor]] = ACER._trust_region_step

    def probed_update(self: Any, batch: TrajectorySamples) -> np.ndarray:
        self._probe_batch = batch
        values = update(self, batch)
        record = {name: float(value) for name, value in zip(acer_module.DIAGNOSTICS, values, strict=True)}
        count[0] += 1
        record.update(timesteps=int(self.num_timesteps), update=count[0], **self._probe_record)
        if not sink:
            sink.append(path.open("a"))
        sink[0].write(json.dumps(record) + "\n")
        sink[0].flush()
        return values

    def probed_trust_region_step(
        self: Any, g: th.Tensor, terms: UpdateTerms, phi: th.Tensor, average_stats: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        z, active = trust_region_step(self, g, terms, phi, average_stats)
        self._probe_record = trust_region_record(self, g, z, terms, phi, average_stats, self._probe_batch)
        return z, active

    def uninstall() -> None:
        ACER._update = update  # type: ignore[method-assign]
        ACER._trust_region_step = trust_region_step  # type: ignore[method-assign]
        ACER._update_probe_installed = False  # type: ignore[attr-defined]
        for file in sink:
            file.close()

    ACER._update = probed_update  # type: ignore[method-assign]
    ACER._trust_region_step = probed_trust_region_step  # type: ignore[method-assign]
    ACER._update_probe_installed = True  # type: ignore[attr-defined]
    return uninstall


# ---------------------------------------------------------------------- summary


def read(path: Path) -> list[dict[str, Any]]:
    """:return: the records of a probe file, in order"""
    with path.open() as lines:
        return [json.loads(line) for line in lines if line.strip()]


def windows(records: Sequence[dict[str, Any]], width: int) -> list[dict[str, float]]:
    """
    The records in windows of ``width`` env steps (by ``timesteps``).

    :return: per non-empty window: ``start``, ``updates``, the means of ``kl_to_average``, ``q_loss``,
        ``trust_region_active``, ``statistics_binds`` and ``probabilities_binds`` (where recorded), and the largest
        ``kl_to_average``, ``grad_norm`` and ``adjustment_max``
    """
    if width <= 0:
        raise ValueError(f"width must be > 0, got {width}")
    groups: dict[int, list[dict[str, Any]]] = {}
    for record in records:
        groups.setdefault(record["timesteps"] // width, []).append(record)
    rows = []
    for index in sorted(groups):
        group = groups[index]
        row: dict[str, float] = {"start": index * width, "updates": len(group)}
        for name in ("kl_to_average", "q_loss", "trust_region_active", "statistics_binds", "probabilities_binds"):
            if name in group[0]:
                row[f"{name}_mean"] = float(np.mean([record[name] for record in group]))
        for name in ("kl_to_average", "grad_norm", "adjustment_max"):
            row[f"{name}_max"] = float(np.max([record[name] for record in group]))
        rows.append(row)
    return rows


def jumps(records: Sequence[dict[str, Any]], kl_jump: float) -> list[dict[str, float]]:
    """
    The updates whose ``kl_to_average`` exceeds ``kl_jump``, grouped by the ``train()`` call (``timesteps``) they
    belong to.

    :return: per call: ``timesteps``, ``updates`` above, and over those updates the largest ``kl_to_average``,
        ``q_loss``, ``grad_norm``, ``q_ret`` and ``adjustment_max``, the smallest ``entropy``, and the mean
        ``trust_region_active`` and ``statistics_binds``
    """
    calls: dict[int, list[dict[str, Any]]] = {}
    for record in records:
        if record["kl_to_average"] > kl_jump:
            calls.setdefault(record["timesteps"], []).append(record)
    rows = []
    for timesteps in sorted(calls):
        group = calls[timesteps]
        row: dict[str, float] = {"timesteps": timesteps, "updates": len(group)}
        for name in ("kl_to_average", "q_loss", "grad_norm", "q_ret", "adjustment_max"):
            row[f"{name}_max"] = float(np.max([record[name] for record in group]))
        row["entropy_min"] = float(np.min([record["entropy"] for record in group]))
        for name in ("trust_region_active", "statistics_binds"):
            row[f"{name}_mean"] = float(np.mean([record[name] for record in group]))
        rows.append(row)
    return rows


def _cell(value: float) -> str:
    """Counts and step numbers in full, other values to 4 significant digits."""
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else f"{value:.4g}"


def _table(rows: Sequence[dict[str, float]]) -> str:
    """A markdown table of rows with the same keys."""
    if not rows:
        return "(none)"
    names = list(rows[0])
    lines = ["| " + " | ".join(names) + " |", "|" + " --- |" * len(names)]
    lines += ["| " + " | ".join(_cell(row[name]) for name in names) + " |" for row in rows]
    return "\n".join(lines)


def summary(path: Path, width: int, kl_jump: float) -> str:
    """:return: the markdown summary of a probe file: its windows, then its jumps"""
    records = read(path)
    if not records:
        raise ValueError(f"{path} holds no records")
    jump_rows = jumps(records, kl_jump)
    return (
        f"{path}: {len(records)} updates, to {records[-1]['timesteps']} steps\n\n"
        f"{_table(windows(records, width))}\n\n"
        f"Updates with kl_to_average > {kl_jump}: {sum(int(row['updates']) for row in jump_rows)}, in "
        f"{len(jump_rows)} train() calls\n\n{_table(jump_rows)}\n"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--probe-out", type=Path, help="train with scripts/train.py (the remaining flags), probed")
    group.add_argument("--summary", type=Path, help="summarise a probe file")
    parser.add_argument("--window", type=int, default=2500, help="--summary: window width in env steps")
    parser.add_argument("--kl-jump", type=float, default=1.0, help="--summary: kl_to_average of a jump")
    args, train_args = parser.parse_known_args(argv)
    if args.summary is not None:
        if train_args:
            parser.error(f"unrecognised arguments: {' '.join(train_args)}")
        print(summary(args.summary, args.window, args.kl_jump))
        return
    th.set_num_threads(1)
    install(args.probe_out)
    sys.argv = [str(ROOT / "scripts" / "train.py"), *train_args]
    runpy.run_path(str(ROOT / "scripts" / "train.py"), run_name="__main__")


if __name__ == "__main__":
    main()

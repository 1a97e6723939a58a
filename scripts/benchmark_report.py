"""
The report side of ``scripts/benchmark.py``: the curve statistics of a run's record (moving mean, steps to a
threshold) and, from the records, the Markdown tables (one per env, with ACER's ``train/`` diagnostics) and the
learning-curve plots. Pure functions of the JSONL records: ``--from-jsonl`` rebuilds everything without training.
"""

import argparse
import glob
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

WINDOW = 10  # episodes in the moving mean of training returns (threshold and curves)
#: ACER's train/ diagnostics in the table under each env: (key, statistic of the run, column title)
DIAGNOSTIC_COLUMNS = (
    ("trust_region_active", "mean", "states where the trust region binds (mean share)"),
    ("trust_region_active", "nonzero", "train() calls where it binds"),
    ("trust_region_adjustment", "mean", "mean norm of g - z"),
    ("kl_to_average", "mean", "KL to average (mean)"),
    ("truncated_weight", "final", "min(c, rho) (last tenth)"),
    ("explained_variance", "final", "explained variance (last tenth)"),
)


def moving_mean(returns: list[float], window: int = WINDOW) -> np.ndarray:
    """Mean of the last ``window`` returns (fewer at the start) after each episode."""
    cumsum = np.cumsum(np.concatenate([[0.0], np.asarray(returns, dtype=float)]))
    ends = np.arange(1, len(returns) + 1)
    starts = np.maximum(ends - window, 0)
    return (cumsum[ends] - cumsum[starts]) / (ends - starts)


def steps_to_threshold(steps: list[int], returns: list[float], threshold: float | None) -> int | None:
    """First ``num_timesteps`` at which the mean of the last ``WINDOW`` (a full window) returns reaches the threshold."""
    if threshold is None or len(returns) < WINDOW:
        return None
    reached = np.flatnonzero(moving_mean(returns)[WINDOW - 1 :] >= threshold)
    return int(steps[reached[0] + WINDOW - 1]) if reached.size else None


def _median_steps(runs: list[dict[str, Any]]) -> float:
    """Median steps to threshold over seeds, a seed that never reached it counting as infinite."""
    return float(np.median([np.inf if r["steps_to_threshold"] is None else r["steps_to_threshold"] for r in runs]))


def _ratio(acer: float, peer: float, budget: int) -> str:
    """ACER/peer ratio of medians; a side that never reached the threshold is bounded by the budget."""
    if np.isfinite(acer) and np.isfinite(peer):
        return f"{acer / peer:.2f}"
    if np.isfinite(acer):
        return f"< {acer / budget:.2f}"
    return f"> {budget / peer:.2f}" if np.isfinite(peer) else "n/a"


def env_table(env_id: str, runs: list[dict[str, Any]], algos: list[str]) -> str:
    """Markdown table of one env: a row per algo, statistics over seeds, ACER/peer ratios."""
    by_algo = {a: [r for r in runs if r["algo"] == a] for a in algos if any(r["algo"] == a for r in runs)}
    budget = max(r["budget"] for r in runs)
    threshold = runs[0]["threshold"]
    acer = by_algo.get("acer")
    threshold_text = "no threshold" if threshold is None else f"threshold {threshold}"
    lines = [
        f"### {env_id} ({budget:,} steps, {threshold_text}, device {runs[0]['device']})",
        "",
        f"| algo | seeds | final eval (mean ± std over seeds) | last {WINDOW} training episodes (mean over seeds) "
        f"| steps to {'threshold' if threshold is None else threshold} (median, seeds reached) "
        "| wall s (median) | steps/s (median) | peak MB (median) | ACER/algo steps to threshold | ACER/algo steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for algo, group in by_algo.items():
        evals = [r["eval_mean"] for r in group]
        last_window = np.mean([np.mean(r["curve_returns"][-WINDOW:]) for r in group if r["curve_returns"]])
        median_steps = _median_steps(group)
        reached = sum(r["steps_to_threshold"] is not None for r in group)
        speed = float(np.median([r["steps_per_s"] for r in group]))
        steps_text = f"{median_steps:,.0f}" if np.isfinite(median_steps) else "not reached"
        steps_cell = "-" if threshold is None else f"{steps_text} ({reached}/{len(group)})"  # no threshold: no steps to it
        ratio_steps = ratio_speed = "-"
        if acer is not None and algo != "acer":
            if threshold is not None:
                ratio_steps = _ratio(_median_steps(acer), median_steps, budget)
            ratio_speed = f"{np.median([r['steps_per_s'] for r in acer]) / speed:.2f}"
        lines.append(
            f"| {algo} | {len(group)} | {np.mean(evals):.1f} ± {np.std(evals):.1f} | {last_window:.1f} "
            f"| {steps_cell} "
            f"| {np.median([r['wall_s'] for r in group]):.1f} | {speed:.0f} "
            f"| {np.median([r['peak_mem_mb'] for r in group]):.0f} | {ratio_steps} | {ratio_speed} |"
        )
    sampled = {algo: [r for r in group if "eval_stochastic_mean" in r] for algo, group in by_algo.items()}
    if any(sampled.values()):  # runs made with --stochastic-eval
        lines += ["", "| algo | seeds | final eval with sampled actions (mean ± std over seeds) |", "|---|---|---|"]
        for algo, group in sampled.items():
            if group:
                values = [r["eval_stochastic_mean"] for r in group]
                lines.append(f"| {algo} | {len(group)} | {np.mean(values):.1f} ± {np.std(values):.1f} |")
    return "\n".join(lines)


def diagnostics_table(env_id: str, runs: list[dict[str, Any]]) -> str:
    """Markdown table of ACER's ``train/`` diagnostics per seed of one env ("" when no run recorded them)."""
    acer = sorted((r for r in runs if r["algo"] == "acer" and r.get("train_diagnostics")), key=lambda r: r["seed"])
    if not acer:
        return ""
    lines = [
        f"ACER's `train/` diagnostics on {env_id}, over every `train()` call of each run:",
        "",
        "| seed | " + " | ".join(title for _, _, title in DIAGNOSTIC_COLUMNS) + " |",
        "|---" * (len(DIAGNOSTIC_COLUMNS) + 1) + "|",
    ]
    for run in acer:
        cells = []
        for key, statistic, _ in DIAGNOSTIC_COLUMNS:
            value = run["train_diagnostics"].get(key, {}).get(statistic)
            cells.append("-" if value is None else f"{value:.3g}")
        lines.append(f"| {run['seed']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report(records: list[dict[str, Any]], args: argparse.Namespace) -> str:
    """All env tables, with how they were made."""
    ok = [r for r in records if "error" not in r]
    if args.from_jsonl:
        notes = (
            f"Rebuilt with `python scripts/benchmark.py {' '.join(sys.argv[1:])}` from runs made earlier: each run's "
            "settings (device, budget, hyperparameters) are in its JSONL record, and its wall time and steps/s depend on "
            "how many runs shared the machine when it was made. "
        )
    else:
        notes = (
            f"Made with `python scripts/benchmark.py {' '.join(sys.argv[1:])}`. Final eval: deterministic, "
            f"{args.eval_episodes} episodes on a separate env per seed. Wall time and steps/s: `learn()` only, one torch "
            f"thread per run, {args.workers} runs in parallel, every algorithm on the same device (`--device "
            f"{args.device}`; A2C and PPO are usually faster on cpu). "
        )
    notes += (
        f"Steps to threshold: first env step at which the mean of the last {WINDOW} training episode returns reaches "
        "the threshold (a seed that never does counts as infinite in the median). Peak memory: max RSS of the run's "
        "own worker process (a fresh process per run, Python and torch included). Ratios below 1 in steps to threshold "
        "and above 1 in steps/s favour ACER."
    )
    tables = []
    for env_id in args.envs:
        runs = [r for r in ok if r["env"] == env_id]
        if runs:  # (--protocol atari100k --from-jsonl: the games that were run)
            tables += [env_table(env_id, runs, args.algos), diagnostics_table(env_id, runs)]
    failed = [
        f"- FAILED {r['env']} {r['algo']} seed {r['seed']}: {r['error'].splitlines()[0]}" for r in records if "error" in r
    ]
    return "\n\n".join([notes, *[t for t in tables if t], *(["\n".join(failed)] if failed else [])]) + "\n"


def smoothed_curves(runs: list[dict[str, Any]], grid: np.ndarray) -> np.ndarray:
    """Per seed, the moving mean of training returns at each grid step (NaN before the first episode)."""
    curves = np.full((len(runs), grid.size), np.nan)
    for row, run in enumerate(runs):
        if run["curve_steps"]:
            index = np.searchsorted(run["curve_steps"], grid, side="right") - 1
            values = moving_mean(run["curve_returns"])
            curves[row] = np.where(index >= 0, values[np.maximum(index, 0)], np.nan)
    return curves


def read_records(paths: list[Path]) -> list[dict[str, Any]]:
    """The run records of ``scripts/benchmark.py``'s JSONL files, in order (blank lines skipped)."""
    return [json.loads(line) for path in paths for line in path.read_text().splitlines() if line.strip()]


def repeated_run(records: list[dict[str, Any]], fields: tuple[str, ...]) -> tuple[Any, ...] | None:
    """
    :param records: run records
    :param fields: the fields that name a run, e.g. ``("env", "algo", "seed")``
    :return: the values of ``fields`` of the first run that appears a second time (it would count twice), or None
    """
    seen: set[tuple[Any, ...]] = set()
    for record in records:
        key = tuple(record[field] for field in fields)
        if key in seen:
            return key
        seen.add(key)
    return None


#: a setting's runs, by (env id, seed)
Runs = dict[tuple[str, int], dict[str, Any]]


def load_setting(spec: str) -> tuple[str, Runs]:
    """
    :param spec: ``LABEL=GLOB``, the glob matching JSONL files of ``scripts/benchmark.py``; several globs are separated
        by commas (``LABEL=GLOB,GLOB``), each of which must match a file
    :return: the label and its runs (the records without an ``error``)
    """
    label, sep, patterns = spec.partition("=")
    if not sep or not label or not patterns:
        raise ValueError(f"--runs {spec!r}: expected LABEL=GLOB")
    paths: list[str] = []
    for pattern in patterns.split(","):
        matched = sorted(glob.glob(pattern))
        if not matched:
            raise ValueError(f"--runs {spec!r}: no file matches {pattern!r}")
        paths += [path for path in matched if path not in paths]  # a file two globs match is read once
    records = [r for r in read_records([Path(path) for path in paths]) if "error" not in r]  # failed runs: nothing to use
    repeated = repeated_run(records, ("env", "seed"))
    if repeated is not None:
        raise ValueError(f"--runs {spec!r}: {repeated[0]} seed {repeated[1]} appears more than once; it would count twice")
    return label, {(r["env"], int(r["seed"])): r for r in records}


def plot_band(ax: Any, runs: list[dict[str, Any]], grid: np.ndarray, color: str, label: str) -> None:
    """On ``ax``: the runs' mean smoothed training return over ``grid`` and its min-max band (where every run has one)."""
    curves = smoothed_curves(runs, grid)  # (n_runs, grid.size)
    keep = ~np.isnan(curves).any(axis=0)
    ax.plot(grid[keep], curves[:, keep].mean(axis=0), color=color, label=f"{label} (n={len(runs)})")
    ax.fill_between(grid[keep], curves[:, keep].min(axis=0), curves[:, keep].max(axis=0), color=color, alpha=0.2)


def plot_env(env_id: str, runs: list[dict[str, Any]], algos: list[str], path: Path) -> None:
    """Learning curves: one panel per peer with ACER against it (mean over seeds, min-max band)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    present = [a for a in algos if any(r["algo"] == a for r in runs)]
    peers = [a for a in present if a != "acer"]
    panels = [["acer", p] for p in peers] if "acer" in present and peers else [present]
    grid = np.linspace(0, max(r["budget"] for r in runs), 200)
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4), sharey=True, squeeze=False)
    for ax, panel in zip(axes[0], panels):
        for algo in panel:
            plot_band(ax, [r for r in runs if r["algo"] == algo], grid, f"C{algos.index(algo)}", algo)
        if runs[0]["threshold"] is not None:
            ax.axhline(runs[0]["threshold"], color="grey", linestyle="--", linewidth=1)
        ax.set(title=" vs ".join(panel), xlabel="env steps", xlim=(0, grid[-1]))
        ax.legend(loc="best")
    axes[0][0].set_ylabel(f"training return (mean of last {WINDOW} episodes)")
    fig.suptitle(f"{env_id}: mean over seeds, min-max band")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)

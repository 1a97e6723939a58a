"""
Learning curves of two or more settings of one algorithm, side by side, from ``scripts/benchmark.py``'s run records:
one panel per env, each setting's mean over the seeds that every setting has run on that env, with a min-max band.
Where ``scripts/benchmark.py``'s own plots put one algorithm against its peers, this puts one trial against another
(a YAML entry against a tuning file, say), on the same seeds::

    python scripts/compare_curves.py --out curves.png \\
        --runs "n_steps 20=docs/benchmarks/atari100k/*_acer_s*_runs.jsonl" \\
               "n_steps 5=docs/benchmarks/atari100k/tuning/*_nsteps5_s*_runs.jsonl"

Each ``--runs`` is ``LABEL=GLOB`` (quote it: the script expands the glob, relative to the working directory).

With ``--own-seeds`` each setting is drawn over every seed it has run on the env, for settings that do not share
their seeds (an entry's three seeds against a peer's one); the panels are then the envs every setting has run on.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from benchmark_report import WINDOW, Runs, load_setting, plot_band


def shared_seeds(settings: list[Runs]) -> dict[str, list[int]]:
    """
    :param settings: each setting's runs
    :return: per env (in the first setting's order), the seeds that every setting has run on it; envs with none left out
    """
    envs = list(dict.fromkeys(env for env, _ in settings[0]))
    seeds = {env: sorted(set.intersection(*({s for e, s in runs if e == env} for runs in settings))) for env in envs}
    return {env: env_seeds for env, env_seeds in seeds.items() if env_seeds}


def own_seeds(settings: list[Runs]) -> dict[str, list[list[int]]]:
    """
    :param settings: each setting's runs
    :return: per env (in the first setting's order) that every setting has run on, each setting's own seeds on it
    """
    envs = list(dict.fromkeys(env for env, _ in settings[0]))
    seeds = {env: [sorted(s for e, s in runs if e == env) for runs in settings] for env in envs}
    return {env: per_setting for env, per_setting in seeds.items() if all(per_setting)}


def plot(labels: list[str], settings: list[Runs], path: Path, each_own_seeds: bool = False) -> dict[str, list[list[int]]]:
    """
    Write the figure.

    :param labels: one per setting
    :param settings: each setting's runs
    :param path: where the PNG goes
    :param each_own_seeds: draw each setting over its own seeds on an env instead of the seeds they all have
    :return: the envs plotted and, per setting, the seeds drawn
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if each_own_seeds:
        panels, missing = own_seeds(settings), "env that each of them has run"
    else:
        panels = {env: [seeds] * len(settings) for env, seeds in shared_seeds(settings).items()}
        missing = "(env, seed) run in common"
    if not panels:
        raise ValueError(f"the settings {labels} have no {missing}")
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.6), squeeze=False)
    for ax, (env, per_setting) in zip(axes[0], panels.items()):
        grid = np.linspace(
            0, max(runs[env, seed]["budget"] for runs, seeds in zip(settings, per_setting) for seed in seeds), 200
        )
        for index, (label, runs, seeds) in enumerate(zip(labels, settings, per_setting)):
            plot_band(ax, [runs[env, seed] for seed in seeds], grid, f"C{index}", label)
        ax.set(title=env, xlabel="env steps", xlim=(0, grid[-1]))
        ax.legend(loc="best", fontsize=8)
    axes[0][0].set_ylabel(f"training return (mean of last {WINDOW} episodes)")
    fig.suptitle(f"mean over the seeds {'each' if each_own_seeds else 'every'} setting has run, min-max band")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return panels


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", required=True, help="LABEL=GLOB, two or more")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--own-seeds", action="store_true", help="each setting over its own seeds on an env")
    args = parser.parse_args(argv)
    if len(args.runs) < 2:
        raise ValueError(f"--runs {args.runs}: give two or more settings to compare")
    labels, settings = zip(*(load_setting(spec) for spec in args.runs))
    panels = plot(list(labels), list(settings), args.out, args.own_seeds)
    if args.own_seeds:
        described = {
            env: ", ".join(f"{label} {seeds}" for label, seeds in zip(labels, per_setting))
            for env, per_setting in panels.items()
        }
    else:
        described = {env: str(per_setting[0]) for env, per_setting in panels.items()}
    print(f"wrote {args.out}: " + "; ".join(f"{env} seeds {seeds}" for env, seeds in described.items()))


if __name__ == "__main__":
    main()

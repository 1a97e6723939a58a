"""Smoke tests of ``scripts/benchmark.py`` on a tiny budget (the script's numbers are not checked here)."""

import json
import os
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "benchmark.py"

# Zoo-format entry exercising the conventions the script must handle (schedule string, expression string)
TINY_ACER_YML = """
CartPole-v1:
  n_envs: 4
  n_timesteps: !!float 2e3
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[32], activation_fn=nn.Tanh)"
  learning_rate: lin_7e-4
  buffer_size: 4000
"""


def _run(*args: str) -> subprocess.CompletedProcess:
    """Run the script with one thread per process, failing with its output if it fails."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return result


def test_benchmark_smoke(tmp_path: Path) -> None:
    acer_yml = tmp_path / "acer.yml"
    acer_yml.write_text(TINY_ACER_YML)
    out = tmp_path / "results"
    result = _run(
        "--envs", "CartPole-v1", "--algos", "acer", "a2c", "--seeds", "0", "--timesteps", "2000",
        "--eval-episodes", "2", "--workers", "2", "--device", "cpu", "--acer-yml", str(acer_yml), "--out", str(out),
    )  # fmt: skip
    records = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert sorted(r["algo"] for r in records) == ["a2c", "acer"]
    for record in records:
        assert "error" not in record, record["error"]
        assert record["env"] == "CartPole-v1" and record["seed"] == 0 and record["timesteps"] >= 2000
        assert len(record["curve_steps"]) == len(record["curve_returns"]) > 0
        assert record["steps_per_s"] > 0 and record["peak_mem_mb"] > 0 and record["threshold"] == 475.0
    table = (out / "table.md").read_text()
    assert "### CartPole-v1" in table and "| acer |" in table and "| a2c |" in table
    assert "| acer |" in result.stdout
    assert (out / "curves_CartPole-v1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # the same tables again from the JSONL, without training; one algo selected
    rebuilt = tmp_path / "rebuilt"
    _run("--from-jsonl", str(out / "runs.jsonl"), "--algos", "a2c", "--out", str(rebuilt))
    # the a2c row up to its ratio-to-ACER columns, which need the acer row
    a2c_row = next(line for line in table.splitlines() if line.startswith("| a2c |")).rsplit("|", 3)[0]
    rebuilt_table = (rebuilt / "table.md").read_text()
    assert a2c_row in rebuilt_table and "| acer |" not in rebuilt_table and "Rebuilt" in rebuilt_table
    assert [json.loads(line)["algo"] for line in (rebuilt / "runs.jsonl").read_text().splitlines()] == ["a2c"]
    # a run given twice would count twice: refused, naming it
    twice = subprocess.run(
        [sys.executable, str(SCRIPT), "--from-jsonl", str(out / "runs.jsonl"), str(out / "runs.jsonl"), "--out", str(rebuilt)],
        capture_output=True,
        text=True,
    )
    assert twice.returncode != 0 and "appears more than once" in twice.stderr


def test_benchmark_throughput_smoke(tmp_path: Path) -> None:
    _run("--throughput", "--timesteps", "800", "--repeats", "1", "--device", "cpu", "--out", str(tmp_path))
    result = json.loads((tmp_path / "throughput.json").read_text())
    assert result["acer_steps_per_s"] > 0 and result["a2c_steps_per_s"] > 0
    assert result["ratio_acer_over_a2c"] > 0

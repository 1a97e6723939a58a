"""scripts/compare_curves.py: which runs it pairs up (the seeds every setting has, per env) and its errors."""

import importlib.util
import json
from pathlib import Path

import pytest

SPEC = importlib.util.spec_from_file_location("compare_curves", Path(__file__).parents[1] / "scripts" / "compare_curves.py")
assert SPEC is not None and SPEC.loader is not None
compare_curves = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(compare_curves)


def record(env: str, seed: int, offset: float) -> dict:
    returns = [offset, offset + 1, offset + 2]
    return {"env": env, "seed": seed, "budget": 100, "curve_steps": [10, 50, 90], "curve_returns": returns}


def write(path: Path, records: list[dict]) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def test_plots_the_seeds_every_setting_has_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # setting a: Pong seeds 0-2, Breakout seed 0, Boxing seed 1 and a failed Qbert seed 0;
    # setting b: Pong seeds 1-2, Breakout seed 0, Qbert seed 0
    failed = {"env": "Qbert", "seed": 0, "error": "x"}
    write(tmp_path / "a_pong.jsonl", [record("Pong", s, 0.0) for s in (0, 1, 2)])
    write(tmp_path / "a_rest.jsonl", [record("Breakout", 0, 0.0), record("Boxing", 1, 0.0), failed])
    b_runs = [record("Pong", 2, 5.0), record("Pong", 1, 5.0), record("Breakout", 0, 5.0), record("Qbert", 0, 5.0)]
    write(tmp_path / "b.jsonl", b_runs)
    out = tmp_path / "curves.png"
    compare_curves.main(["--runs", f"a={tmp_path}/a_*.jsonl", f"b={tmp_path}/b.jsonl", "--out", str(out)])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the panels, in a's order: Boxing has only a's run, Qbert only a failed one in a
    assert capsys.readouterr().out == f"wrote {out}: Pong seeds [1, 2]; Breakout seeds [0]\n"


def test_bad_input_names_the_offending_value(tmp_path: Path) -> None:
    write(tmp_path / "a.jsonl", [record("Pong", 0, 0.0)])
    write(tmp_path / "twice.jsonl", [record("Pong", 0, 0.0), record("Pong", 0, 1.0)])
    write(tmp_path / "other.jsonl", [record("Breakout", 0, 0.0)])
    with pytest.raises(ValueError, match="'no-label'"):
        compare_curves.load_setting("no-label")
    with pytest.raises(ValueError, match="missing"):
        compare_curves.load_setting(f"a={tmp_path}/missing*.jsonl")
    with pytest.raises(ValueError, match="Pong seed 0 appears more than once"):
        compare_curves.load_setting(f"a={tmp_path}/twice.jsonl")
    with pytest.raises(ValueError, match=r"'nothing\*\.jsonl'"):
        compare_curves.load_setting(f"a={tmp_path}/a.jsonl,nothing*.jsonl")
    with pytest.raises(ValueError, match="two or more"):
        compare_curves.main(["--runs", f"a={tmp_path}/a.jsonl", "--out", str(tmp_path / "x.png")])
    with pytest.raises(ValueError, match="no \\(env, seed\\) run in common"):
        compare_curves.main(["--runs", f"a={tmp_path}/a.jsonl", f"b={tmp_path}/other.jsonl", "--out", str(tmp_path / "x.png")])


def test_own_seeds_draws_each_setting_over_all_its_seeds(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the entry: Pong seeds 0-2, Breakout seed 1; a peer: Pong seed 0 only, Qbert seed 0
    write(tmp_path / "entry.jsonl", [record("Pong", s, 0.0) for s in (2, 0, 1)] + [record("Breakout", 1, 0.0)])
    write(tmp_path / "peer.jsonl", [record("Pong", 0, 5.0)])
    write(tmp_path / "peer_qbert.jsonl", [record("Qbert", 0, 5.0)])
    out = tmp_path / "curves.png"
    # two globs for the peer, the second matching the first's file again: read once
    runs = [f"entry={tmp_path}/entry.jsonl", f"peer={tmp_path}/peer_qbert.jsonl,{tmp_path}/peer*.jsonl"]
    compare_curves.main(["--runs", *runs, "--out", str(out), "--own-seeds"])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Pong is the only env both have run; each keeps its own seeds on it (without the flag: seed 0 alone)
    assert capsys.readouterr().out == f"wrote {out}: Pong seeds entry [0, 1, 2], peer [0]\n"
    compare_curves.main(["--runs", *runs, "--out", str(out)])
    assert capsys.readouterr().out == f"wrote {out}: Pong seeds [0]\n"
    write(tmp_path / "other.jsonl", [record("Boxing", 0, 0.0)])
    with pytest.raises(ValueError, match="no env that each of them has run"):
        compare_curves.main(["--runs", runs[0], f"b={tmp_path}/other.jsonl", "--out", str(out), "--own-seeds"])

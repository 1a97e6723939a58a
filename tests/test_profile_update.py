"""scripts/profile_update.py: the profile of a short learn() and the per-operator table."""

import importlib.util
import itertools
from pathlib import Path

import pytest

SPEC = importlib.util.spec_from_file_location("profile_update", Path(__file__).parents[1] / "scripts" / "profile_update.py")
assert SPEC is not None and SPEC.loader is not None
profile_update = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(profile_update)
OperatorTime = profile_update.OperatorTime


def test_by_operator_adds_the_shapes_of_each_operator() -> None:
    rows = [
        OperatorTime("aten::tanh", "[[7, 320, 64]]", 3, 6.0, 0.3),
        OperatorTime("aten::mm", "[[8, 3], [3, 64]]", 10, 8.0, 0.4),
        OperatorTime("aten::tanh", "[[320, 64]]", 5, 4.0, 0.2),
        OperatorTime("aten::add", "[[8]]", 1, 2.0, 0.1),
    ]
    merged = profile_update.by_operator(rows)
    assert [row.name for row in merged] == ["aten::tanh", "aten::mm", "aten::add"]  # 10 ms, 8 ms, 2 ms
    assert merged[0] == OperatorTime("aten::tanh", "all", 8, 10.0, pytest.approx(0.5))


def test_profile_of_a_short_learn_covers_the_update() -> None:
    rows = profile_update.profile_learn("Pendulum-v1", timesteps=320, warmup=160)
    names = {row.name for row in rows}
    # the acting and the update: the networks' layers, the backward pass and Adam
    assert {"aten::addmm", "aten::tanh", "aten::tanh_backward"} <= names
    assert any(name.startswith("Optimizer.step") for name in names)
    assert sum(row.share for row in rows) == pytest.approx(1.0)
    assert all(a.self_cpu_ms >= b.self_cpu_ms for a, b in itertools.pairwise(rows))


@pytest.mark.parametrize("timesteps, warmup", [(0, 10), (100, -1)])
def test_profile_rejects_bad_budgets(timesteps: int, warmup: int) -> None:
    with pytest.raises(ValueError, match=f"timesteps={timesteps}, warmup={warmup}"):
        profile_update.profile_learn("Pendulum-v1", timesteps=timesteps, warmup=warmup)


def test_throughput_model_rejects_other_algorithms() -> None:
    with pytest.raises(ValueError, match="algo='dqn'"):
        profile_update.throughput_model("dqn", "CartPole-v1", seed=0, device="cpu")

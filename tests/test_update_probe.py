"""scripts/update_probe.py: one record per ACER update, what it says the trust region did, and its summary."""

import importlib.util
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th

from sb3_acer import ACER

SCRIPTS = Path(__file__).parents[1] / "scripts"
SPEC = importlib.util.spec_from_file_location("update_probe", SCRIPTS / "update_probe.py")
assert SPEC is not None and SPEC.loader is not None
update_probe = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(update_probe)


def _train(path: Path, **kwargs: Any) -> tuple[ACER, list[dict[str, Any]]]:
    """A tiny CartPole ACER trained with the probe installed; the probe is removed after it."""
    th.set_num_threads(1)
    settings: dict[str, Any] = dict(
        n_envs=2, n_steps=4, replay_ratio=2, replay_start=40, batch_size=2, policy_kwargs=dict(net_arch=[16]), seed=0
    )
    settings.update(kwargs)
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env("CartPole-v1", n_envs=settings.pop("n_envs"), seed=0)
    model = ACER("MlpPolicy", env, **settings)
    uninstall = update_probe.install(path)
    try:
        model.learn(200)
    finally:
        uninstall()
    return model, update_probe.read(path)


@pytest.fixture
def probe_file(tmp_path: Path) -> Iterator[Path]:
    yield tmp_path / "probe" / "updates.jsonl"
    assert not getattr(ACER, "_update_probe_installed", False), "the probe was left installed"


def test_one_record_per_update_in_order(probe_file: Path) -> None:
    model, records = _train(probe_file, trust_region_space="probabilities")
    assert len(records) == model._n_updates > 0
    assert [record["update"] for record in records] == list(range(1, len(records) + 1))
    steps = [record["timesteps"] for record in records]
    assert steps == sorted(steps) and steps[-1] == model.num_timesteps
    assert {"kl_to_average", "q_loss", "grad_norm", "trust_region_active"} <= set(records[0])


def test_removed_probe_records_nothing(probe_file: Path, tmp_path: Path) -> None:
    _train(probe_file)
    size = probe_file.stat().st_size
    ACER("MlpPolicy", "CartPole-v1", n_steps=4, replay_start=0, policy_kwargs=dict(net_arch=[16]), seed=0).learn(40)
    assert probe_file.stat().st_size == size


def test_installing_twice_is_refused(probe_file: Path) -> None:
    uninstall = update_probe.install(probe_file)
    try:
        with pytest.raises(RuntimeError, match="already installed"):
            update_probe.install(probe_file)
    finally:
        uninstall()


@pytest.mark.parametrize("space", ["statistics", "probabilities"])
def test_share_where_the_model_binds_is_the_recorded_share(probe_file: Path, space: str) -> None:
    # delta small enough to bind on some states: the probe's own test of k . g > delta, for the space the model
    # projects on, must give the share the model logged as trust_region_active
    # (ent_coef large, so that a G without the entropy term would bind elsewhere)
    _, records = _train(probe_file, trust_region_space=space, trust_region_delta=1e-4, ent_coef=0.5)
    field = f"{space}_binds"
    recorded = np.array([record["trust_region_active"] for record in records])
    probed = np.array([record[field] for record in records])
    assert recorded.max() > 0
    np.testing.assert_allclose(probed, recorded, atol=1e-6)


def test_without_the_trust_region_the_step_is_the_gradient(probe_file: Path) -> None:
    _, records = _train(probe_file, trust_region=False)
    assert all(record["adjustment_max"] == 0.0 for record in records)
    np.testing.assert_allclose([record["step_ratio_max"] for record in records], 1.0, rtol=1e-6)
    assert all(record["step_ratio_above_2"] == 0.0 for record in records)


def test_largest_state_is_a_state_of_the_batch(probe_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(update_probe, "LARGEST_ABOVE", -1.0)  # record the largest state of every update
    _, records = _train(probe_file, trust_region_space="probabilities", trust_region_delta=1e-4)
    for record in records:
        largest = record["largest"]
        assert largest["action"] in (0, 1)
        for name in ("log_pi", "log_pi_avg", "log_mu"):  # log-probabilities of the 2 actions
            assert np.logaddexp(*largest[name]) == pytest.approx(0.0, abs=1e-5)
        # rho = pi(a) / mu(a) of the recorded action
        action = largest["action"]
        assert largest["rho"] == pytest.approx(np.exp(largest["log_pi"][action] - largest["log_mu"][action]), rel=1e-4)


def test_trust_region_record_against_hand_computed_values() -> None:
    from types import SimpleNamespace

    from sb3_acer.distributions import CategoricalLogits
    from sb3_acer.surrogates import PolicySurrogate
    from sb3_acer.terms import UpdateTerms

    delta = 0.07
    model = SimpleNamespace(policy=SimpleNamespace(distribution=CategoricalLogits(2)), trust_region_delta=delta, ent_coef=0.0)
    phi = th.zeros(2, 2)  # pi = [0.5, 0.5] in both states
    average_stats = th.log(th.tensor([[0.25, 0.75], [0.5, 0.5]]))
    # state 0: G / pi = [-0.2, 0], k = -pi_avg / pi = [-0.5, -1.5]: k . (G / pi) = 0.1 > delta (binds on the probabilities)
    # state 1: k = [-1, -1], G / pi = [0.1, 0]: -0.1 (does not bind)
    log_prob_grad = th.tensor([[-0.1, 0.0], [0.05, 0.0]])
    # on the logits: k_phi = pi - pi_avg = [0.25, -0.25] and [0, 0]; k_phi . g = 0.1 > delta in state 0 only
    g = th.tensor([[0.2, -0.2], [0.3, -0.4]])
    z = g + th.tensor([[1.0, 0.0], [3.0, 4.0]])  # ||g - z|| = 1 and 5
    zeros = th.zeros(2)
    terms = UpdateTerms(
        PolicySurrogate(zeros, zeros, zeros),
        g,
        zeros,
        th.tensor([0.5, 2.5]),
        th.tensor(0.0),
        th.tensor([1.0, 0.8]),
        log_prob_grad,
    )
    batch = SimpleNamespace(actions=th.tensor([[0, 1]]), behaviour_stats=th.log(th.tensor([[[0.6, 0.4], [0.3, 0.7]]])))
    record = update_probe.trust_region_record(model, g, z, terms, phi, average_stats, batch)
    assert record["probabilities_binds"] == 0.5 and record["statistics_binds"] == 0.5
    assert record["adjustment_max"] == pytest.approx(5.0)
    ratios = [np.hypot(1.2, -0.2) / np.hypot(0.2, 0.2), np.hypot(3.3, 3.6) / 0.5]  # ||z|| / ||g||: 4.30, 9.77
    assert record["step_ratio_max"] == pytest.approx(ratios[1])
    assert record["step_ratio_p99"] == pytest.approx(np.quantile(ratios, 0.99))
    assert record["step_ratio_above_2"] == 1.0
    largest = record["largest"]  # state 1, the largest adjustment
    assert largest["action"] == 1 and largest["q_ret"] == 2.5 and largest["rho"] == pytest.approx(0.8)
    np.testing.assert_allclose(np.exp(largest["log_mu"]), [0.3, 0.7], rtol=1e-6)
    np.testing.assert_allclose(np.exp(largest["log_pi_avg"]), [0.5, 0.5], rtol=1e-6)
    np.testing.assert_allclose(largest["G"], [0.05, 0.0], rtol=1e-6)


RECORDS = [
    # timesteps, kl, q_loss, grad_norm, entropy, q_ret, active, statistics_binds, adjustment_max
    (100, 0.1, 1.0, 0.5, 2.0, 0.3, 0.2, 0.0, 0.01),
    (100, 2.0, 3.0, 7.0, 0.5, 1.0, 0.1, 0.5, 0.02),
    (120, 5.0, 9.0, 40.0, 0.0, 8.0, 0.3, 1.0, 3.0),
    (120, 0.2, 1.0, 1.0, 1.5, 0.4, 0.0, 0.0, 0.0),
    (260, 4.0, 2.0, 2.0, 0.1, 2.0, 0.4, 0.25, 0.5),
]
NAMES = [
    "timesteps",
    "kl_to_average",
    "q_loss",
    "grad_norm",
    "entropy",
    "q_ret",
    "trust_region_active",
    "statistics_binds",
    "adjustment_max",
]


def _records() -> list[dict[str, Any]]:
    return [dict(zip(NAMES, row, strict=True)) for row in RECORDS]


def test_windows_by_env_steps() -> None:
    rows = update_probe.windows(_records(), width=200)
    assert [row["start"] for row in rows] == [0, 200]
    assert [row["updates"] for row in rows] == [4, 1]
    assert rows[0]["kl_to_average_mean"] == pytest.approx((0.1 + 2.0 + 5.0 + 0.2) / 4)
    assert rows[0]["grad_norm_max"] == 40.0 and rows[0]["adjustment_max_max"] == 3.0
    assert rows[1]["statistics_binds_mean"] == 0.25
    assert "probabilities_binds_mean" not in rows[0]
    with pytest.raises(ValueError, match="width must be > 0, got 0"):
        update_probe.windows(_records(), width=0)


def test_jumps_grouped_by_train_call() -> None:
    rows = update_probe.jumps(_records(), kl_jump=1.0)
    assert [(row["timesteps"], row["updates"]) for row in rows] == [(100, 1), (120, 1), (260, 1)]
    assert rows[1]["kl_to_average_max"] == 5.0 and rows[1]["entropy_min"] == 0.0 and rows[1]["q_ret_max"] == 8.0
    rows = update_probe.jumps(_records(), kl_jump=0.15)  # 2.0 at 100; 5.0 and 0.2 at 120; 4.0 at 260
    assert [(row["timesteps"], row["updates"]) for row in rows] == [(100, 1), (120, 2), (260, 1)]
    assert rows[1]["trust_region_active_mean"] == pytest.approx(0.15)
    assert rows[1]["q_loss_max"] == 9.0
    rows = update_probe.jumps(_records(), kl_jump=2.0)  # strictly above: 2.0 at 100 is not a jump
    assert [row["timesteps"] for row in rows] == [120, 260]


def test_summary_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "probe.jsonl"
    path.write_text("".join(json.dumps(record) + "\n" for record in _records()))
    update_probe.main(["--summary", str(path), "--window", "200", "--kl-jump", "1"])
    out = capsys.readouterr().out
    assert "5 updates, to 260 steps" in out
    assert "Updates with kl_to_average > 1.0: 3, in 3 train() calls" in out
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    with pytest.raises(ValueError, match="holds no records"):
        update_probe.summary(empty, 100, 1.0)
    with pytest.raises(SystemExit):
        update_probe.main(["--summary", str(path), "--seed", "3"])


def test_benchmark_probe_flag_reaches_the_run_specs() -> None:
    sys.path.insert(0, str(SCRIPTS))
    try:
        import benchmark
    finally:
        sys.path.remove(str(SCRIPTS))
    args = benchmark.parse_args(["--envs", "CartPole-v1", "--algos", "acer", "--seeds", "0", "--probe", "runs/probe"])
    specs = benchmark.plan_runs(args)
    assert [spec.probe_dir for spec in specs] == ["runs/probe"]

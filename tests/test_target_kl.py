"""
``target_kl``: the limit on how far one ``train()`` call moves the policy, measured as ``KL[mu || pi]`` on the segment
just collected. The KLs are recomputed here from the buffer's own arrays with ``th.distributions``, and the stop rule
is checked call by call against them.
"""

from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from test_wiring import make_env, make_model
from torch.distributions import Categorical, Normal, kl_divergence

from sb3_acer import ACER
from sb3_acer.distributions import CategoricalLogits, DiagGaussian

N_REPLAYED = 4  # the Poisson draw of every call, fixed


def test_behaviour_kl_matches_torch_distributions() -> None:
    gen = th.Generator().manual_seed(0)
    logits = th.randn(7, 4, generator=gen, dtype=th.float64) * 2.0
    behaviour_log_probs = th.log_softmax(th.randn(7, 4, generator=gen, dtype=th.float64) * 2.0, dim=-1)
    expected = kl_divergence(Categorical(logits=behaviour_log_probs), Categorical(logits=logits))
    th.testing.assert_close(CategoricalLogits(4).behaviour_kl(behaviour_log_probs, logits), expected)

    mean, log_std = th.randn(7, 3, generator=gen, dtype=th.float64), th.randn(7, 3, generator=gen, dtype=th.float64) * 0.5
    behaviour = th.cat([mean + th.randn(7, 3, generator=gen, dtype=th.float64), log_std - 0.4], dim=-1)
    reference = kl_divergence(Normal(behaviour[:, :3], behaviour[:, 3:].exp()), Normal(mean, log_std.exp())).sum(-1)
    learned = DiagGaussian(3, learn_std=True, log_std=th.zeros(3, dtype=th.float64))
    th.testing.assert_close(learned.behaviour_kl(behaviour, th.cat([mean, log_std], dim=-1)), reference)
    fixed = DiagGaussian(3, learn_std=False, log_std=th.full((3,), -0.3, dtype=th.float64))  # the std is not in phi
    reference = kl_divergence(Normal(behaviour[:, :3], behaviour[:, 3:].exp()), Normal(mean, np.exp(-0.3))).sum(-1)
    th.testing.assert_close(fixed.behaviour_kl(behaviour, mean), reference)


def reference_kl(model: ACER) -> float:
    """``KL[mu || pi]`` over the newest ``n_steps`` steps of every env, read from the buffer's arrays."""
    buffer = model.replay_buffer
    rows = (buffer.pos - model.n_steps + np.arange(model.n_steps)) % buffer.buffer_size
    # (T, n_envs, ...) -> (T * n_envs, ...)
    obs = th.as_tensor(buffer.observations[rows].reshape(-1, *buffer.obs_shape))
    mu = th.as_tensor(buffer.behaviour_stats[rows].reshape(len(rows) * buffer.n_envs, -1)).double()
    with th.no_grad():
        stats, _ = model.policy.statistics(obs)
    stats = stats.double()
    if isinstance(model.action_space, spaces.Discrete):
        return float(kl_divergence(Categorical(logits=mu), Categorical(logits=stats)).mean())
    d = model.action_space.shape[0]
    mean, log_std = stats[:, :d], stats[:, d:].clamp(-20.0, 2.0)
    return float(kl_divergence(Normal(mu[:, :d], mu[:, d:].exp()), Normal(mean, log_std.exp())).sum(-1).mean())


def record_calls(model: ACER, monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """For every ``train()`` call: the reference KL after each of its updates and what the call logged."""
    calls: list[dict[str, Any]] = []
    update, train = model._update, model.train

    def spy_update(batch: Any) -> Any:
        out = update(batch)
        calls[-1]["kls"].append(reference_kl(model))
        return out

    def spy_train(gradient_steps: int, batch_size: int) -> None:
        calls.append({"kls": []})
        train(gradient_steps, batch_size)
        logged = model.logger.name_to_value
        calls[-1].update({key: logged[f"train/{key}"] for key in ("kl_to_behaviour", "updates_skipped")})

    monkeypatch.setattr(model, "_update", spy_update)
    monkeypatch.setattr(model, "train", spy_train)
    monkeypatch.setattr(np.random, "poisson", lambda lam: N_REPLAYED)
    return calls


@pytest.mark.parametrize("continuous", [False, True])
def test_replayed_updates_stop_once_the_kl_exceeds_one_and_a_half_target_kl(
    continuous: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    target_kl = 2e-4
    model = make_model(continuous, replay_ratio=1.0, learning_rate=3e-3, target_kl=target_kl)
    calls = record_calls(model, monkeypatch)
    model.learn(400)
    assert len(calls) == 400 // (model.n_steps * model.n_envs)
    limit = 1.5 * target_kl
    continued_between = 0  # checks with target_kl < KL <= 1.5 target_kl, after which the call went on
    for call in calls:
        kls = call["kls"]
        # every update but the last of a call left the KL within the limit
        assert all(kl <= limit for kl in kls[:-1]), kls
        continued_between += sum(target_kl < kl <= limit for kl in kls[:-1])
        if len(kls) < 1 + N_REPLAYED:
            assert kls[-1] > limit, kls
        assert call["updates_skipped"] == 1 + N_REPLAYED - len(kls)
        assert call["kl_to_behaviour"] == pytest.approx(kls[-1], rel=1e-4, abs=1e-7)
    n_updates = [len(call["kls"]) for call in calls]
    assert min(n_updates) < 1 + N_REPLAYED, n_updates  # some calls stop early
    assert max(n_updates) > 1, n_updates  # and not all after the on-policy update
    assert continued_between > 0  # the limit is 1.5 target_kl, not target_kl


@pytest.mark.parametrize("continuous", [False, True])
def test_without_target_kl_every_update_runs_and_the_kl_is_logged(continuous: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    model = make_model(continuous, replay_ratio=1.0, learning_rate=3e-3)
    calls = record_calls(model, monkeypatch)
    model.learn(200)
    assert [len(call["kls"]) for call in calls] == [1 + N_REPLAYED] * len(calls)
    for call in calls:
        assert call["updates_skipped"] == 0
        assert call["kl_to_behaviour"] == pytest.approx(call["kls"][-1], rel=1e-4, abs=1e-7)
    assert max(call["kl_to_behaviour"] for call in calls) > 1e-4  # the policy moved


@pytest.mark.parametrize("policy", ["MlpPolicy", "MlpLstmPolicy"])
def test_kl_to_behaviour_is_zero_where_the_policy_did_not_move(policy: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The segment's stored mu is the policy the call starts with (an LSTM unrolled from the stored states too)."""
    model = ACER(policy, make_env(False), n_steps=5, replay_start=0, batch_size=4, policy_kwargs=dict(net_arch=[16]), seed=1)
    monkeypatch.setattr(model.policy.optimizer, "step", lambda *args, **kwargs: None)
    logged: list[float] = []
    train = model.train

    def spy_train(gradient_steps: int, batch_size: int) -> None:
        train(gradient_steps, batch_size)
        logged.append(model.logger.name_to_value["train/kl_to_behaviour"])

    monkeypatch.setattr(model, "train", spy_train)
    model.learn(100)
    assert len(logged) == 10
    assert max(logged) <= 1e-6, logged


def test_a_limit_that_never_binds_changes_nothing() -> None:
    models = []
    for target_kl in (None, 1e9):
        models.append(make_model(False, replay_ratio=2.0, target_kl=target_kl))  # seeds the global generators
        models[-1].learn(300)
    first, second = (model.policy.state_dict() for model in models)
    for key in first:
        th.testing.assert_close(first[key], second[key], rtol=0, atol=0, msg=key)


@pytest.mark.parametrize("target_kl", [0.0, -0.1, float("nan"), float("inf")])
def test_invalid_target_kl_is_refused(target_kl: float) -> None:
    with pytest.raises(ValueError, match=f"target_kl must be None or > 0, got {target_kl!r}"):
        make_model(False, target_kl=target_kl)


def test_target_kl_is_saved(tmp_path: Any) -> None:
    model = make_model(False, target_kl=0.02)
    model.save(tmp_path / "model")
    assert ACER.load(tmp_path / "model").target_kl == 0.02
    with pytest.raises(ValueError, match="target_kl must be None or > 0, got -1"):
        ACER.load(tmp_path / "model", target_kl=-1)


class BatchNormExtractor(BaseFeaturesExtractor):
    """A features extractor with running statistics, which only a forward pass in training mode changes."""

    def __init__(self, observation_space: spaces.Box, features_dim: int = 8) -> None:
        super().__init__(observation_space, features_dim)
        self.net = th.nn.Sequential(
            th.nn.Flatten(), th.nn.Linear(int(np.prod(observation_space.shape)), features_dim), th.nn.BatchNorm1d(features_dim)
        )

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.net(observations)


@pytest.mark.parametrize("target_kl", [None, 1e9])
def test_the_kl_measurement_leaves_batch_norm_statistics_alone(
    target_kl: float | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The KL is a measurement: the updates move the running statistics, the measurement after them does not."""
    policy_kwargs = dict(net_arch=[16], features_extractor_class=BatchNormExtractor)
    model = ACER(
        "MlpPolicy",
        make_env(False),
        n_steps=5,
        replay_start=0,
        batch_size=4,
        replay_ratio=1.0,
        seed=0,
        target_kl=target_kl,
        policy_kwargs=policy_kwargs,
    )
    norms = [module for module in model.policy.modules() if isinstance(module, th.nn.BatchNorm1d)]
    assert norms
    measure, update = model._kl_to_behaviour, model._update
    moved_by_updates, seen = [], []

    def running(module: th.nn.BatchNorm1d) -> tuple[th.Tensor, ...]:
        return module.running_mean.clone(), module.running_var.clone(), module.num_batches_tracked.clone()

    def spy_update(batch: Any) -> Any:
        tracked = [int(module.num_batches_tracked) for module in norms]
        result = update(batch)
        moved_by_updates.append(any(n != int(module.num_batches_tracked) for n, module in zip(tracked, norms, strict=True)))
        return result

    def spy_measure(latest: Any) -> float:
        before = [running(module) for module in norms]
        kl = measure(latest)
        for (mean, var, tracked), module in zip(before, norms, strict=True):
            th.testing.assert_close(module.running_mean, mean, rtol=0, atol=0)
            th.testing.assert_close(module.running_var, var, rtol=0, atol=0)
            assert int(module.num_batches_tracked) == int(tracked)
        seen.append(model.policy.training)  # back in training mode for the next update
        return kl

    monkeypatch.setattr(model, "_update", spy_update)
    monkeypatch.setattr(model, "_kl_to_behaviour", spy_measure)
    model.learn(100)
    assert seen and all(seen)
    assert moved_by_updates and all(moved_by_updates)

"""
What ``ACER.train()`` feeds each piece of the update, checked against an independent re-implementation.

The reference below is written from the paper (Algorithms 2 and 3, eq. 5, 9-12, 14, 16, 21) with explicit loops
over steps and segments and ``torch.distributions``; it shares no code with ``sb3_acer`` beyond the network
modules themselves. Spies record what ``train()`` really did: the batches each update used, the parameters and
gradients at each optimizer step, the samples of the stochastic dueling network. The reference then recomputes
every update's gradient from the same parameters and batch, and the two must agree parameter by parameter.
"""

import copy
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit
from helpers import spy_log_ratios
from stable_baselines3.common.vec_env import DummyVecEnv
from torch.distributions import Normal, kl_divergence
from torch.nn import functional as F

import sb3_acer.acer as acer_module
import sb3_acer.terms as terms_module
from sb3_acer import ACER
from sb3_acer.buffers import TrajectorySamples


class NoisyChainEnv(gym.Env):
    """
    Random 3-d observations, a reward that depends on the observation and the action, terminations at random
    (probability 0.15 a step) and, under ``TimeLimit``, truncations: every kind of episode end shows up inside
    short segments.
    """

    def __init__(self, continuous: bool) -> None:
        self.observation_space = spaces.Box(-5.0, 5.0, shape=(3,), dtype=np.float32)
        self.action_space = spaces.Box(-2.0, 2.0, shape=(2,), dtype=np.float32) if continuous else spaces.Discrete(3)
        self._obs = np.zeros(3, dtype=np.float32)

    def _next_obs(self) -> np.ndarray:
        self._obs = self.np_random.normal(size=3).astype(np.float32)
        return self._obs

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return self._next_obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        action_value = float(np.sum(action)) if isinstance(self.action_space, spaces.Box) else float(action) - 1.0
        reward = float(self._obs[0] * action_value - 0.1 * action_value**2 + self._obs[1])
        terminated = bool(self.np_random.random() < 0.15)
        return self._next_obs(), reward, terminated, False, {}


def make_env(continuous: bool, n_envs: int = 2) -> DummyVecEnv:
    return DummyVecEnv([lambda: TimeLimit(NoisyChainEnv(continuous), max_episode_steps=6) for _ in range(n_envs)])


#: small c and delta so that truncation, bias correction and the trust region are all active on a perturbed policy
WIRING = dict(
    n_steps=5,
    buffer_size=400,
    batch_size=6,
    replay_start=0,
    gamma=0.9,
    ent_coef=0.1,
    q_coef=0.7,
    max_grad_norm=1e9,  # no clipping: the reference compares raw gradients
    truncation_clip=1.5,
    trust_region_delta=0.02,
    average_decay=0.8,
    n_sdn_samples=3,
)


def make_model(continuous: bool, learn_std: bool = True, **kwargs: Any) -> ACER:
    policy_kwargs = dict(net_arch=dict(pi=[16], vf=[16]), learn_std=learn_std, log_std_init=-0.3)
    return ACER("MlpPolicy", make_env(continuous), seed=0, policy_kwargs=policy_kwargs, **{**WIRING, **kwargs})


class Recorder:
    """Spies on one ``train()`` call: the batch of each update, the state and gradients at each optimizer step."""

    def __init__(self, model: ACER, monkeypatch: pytest.MonkeyPatch) -> None:
        self.model = model
        self.batches: list[TrajectorySamples] = []
        self.latest: list[tuple[TrajectorySamples, int]] = []
        self.sampled: list[TrajectorySamples] = []
        self.states: list[dict[str, th.Tensor]] = []  # policy state_dict before each step
        self.grads: list[dict[str, th.Tensor]] = []
        self.after_step: list[dict[str, th.Tensor]] = []
        self.samples: list[tuple[th.Tensor, int | None, th.Tensor]] = []
        policy, buffer = model.policy, model.replay_buffer
        names = {param: name for name, param in policy.named_parameters()}
        update, latest, sample = model._update, buffer.latest, buffer.sample
        step, draw = policy.optimizer.step, policy.distribution.sample

        def spy_update(batch: TrajectorySamples) -> Any:
            self.batches.append(batch)
            return update(batch)

        def spy_latest(n_steps: int, env: Any = None) -> TrajectorySamples:
            out = latest(n_steps, env)
            self.latest.append((out, n_steps))
            return out

        def spy_sample(*args: Any, **kwargs: Any) -> TrajectorySamples:
            out = sample(*args, **kwargs)
            self.sampled.append(out)
            return out

        def spy_step(*args: Any, **kwargs: Any) -> Any:
            self.states.append({key: value.detach().clone() for key, value in policy.state_dict().items()})
            self.grads.append(
                {names[p]: p.grad.detach().clone() for group in policy.optimizer.param_groups for p in group["params"]}
            )
            out = step(*args, **kwargs)
            self.after_step.append({key: value.detach().clone() for key, value in policy.state_dict().items()})
            return out

        def spy_draw(stats: th.Tensor, n_samples: int | None = None) -> th.Tensor:
            out = draw(stats, n_samples)
            self.samples.append((stats.detach().clone(), n_samples, out.clone()))
            return out

        monkeypatch.setattr(model, "_update", spy_update)
        monkeypatch.setattr(buffer, "latest", spy_latest)
        monkeypatch.setattr(buffer, "sample", spy_sample)
        monkeypatch.setattr(policy.optimizer, "step", spy_step)
        monkeypatch.setattr(policy.distribution, "sample", spy_draw)


# ---------------------------------------------------------------------------------------------- the reference


def _segment_targets(
    rewards: th.Tensor,
    q_taken: th.Tensor,
    values: th.Tensor,
    extra_values: th.Tensor,
    traces: th.Tensor,
    batch: TrajectorySamples,
    gamma: float,
) -> th.Tensor:
    """
    Eq. 5 by explicit recursion, segment by segment: ``Q^ret_t = r_t + gamma V(x_{t+1})`` at an episode end or the
    last step, else ``r_t + gamma (c_{t+1} (Q^ret_{t+1} - Q_{t+1}) + V_{t+1})``, where ``V(x_{t+1})`` is 0 after a
    termination, V of the terminal observation after a truncation, V of the bootstrap observation after ``T - 1``.
    """
    n_steps, n_seg = rewards.shape
    terminal_rows = {}  # (t, b) of each truncated step -> its row among the K terminal observations
    for t in range(n_steps):
        for b in range(n_seg):
            if batch.truncated[t, b] > 0:
                terminal_rows[(t, b)] = len(terminal_rows)
    q_ret = th.zeros_like(rewards)
    for b in range(n_seg):
        for t in reversed(range(n_steps)):
            if batch.terminated[t, b] > 0:
                next_value = th.zeros((), dtype=rewards.dtype)
            elif batch.truncated[t, b] > 0:
                next_value = extra_values[n_seg + terminal_rows[(t, b)]]
            elif t == n_steps - 1:
                next_value = extra_values[b]
            else:
                next_value = values[t + 1, b]
            ended = batch.terminated[t, b] > 0 or batch.truncated[t, b] > 0
            if ended or t == n_steps - 1:
                q_ret[t, b] = rewards[t, b] + gamma * next_value
            else:
                correction = traces[t + 1, b] * (q_ret[t + 1, b] - q_taken[t + 1, b])
                q_ret[t, b] = rewards[t, b] + gamma * (next_value + correction)
    return q_ret


def _projection(g: th.Tensor, k: th.Tensor, delta: float) -> th.Tensor:
    """Eq. 12, row by row: ``z = g - max(0, (k.g - delta) / ||k||^2) k``."""
    z = g.clone()
    for i in range(g.shape[0]):
        k_dot_g, k_sq = float(k[i] @ g[i]), float(k[i] @ k[i])
        if k_sq > 0 and k_dot_g > delta:
            z[i] = g[i] - (k_dot_g - delta) / k_sq * k[i]
    return z


def _double_batch(batch: TrajectorySamples) -> TrajectorySamples:
    return TrajectorySamples(*(t.double() if isinstance(t, th.Tensor) and t.is_floating_point() else t for t in batch))


def reference_gradients(
    model: ACER, state: dict[str, th.Tensor], batch: TrajectorySamples, samples: list[tuple[th.Tensor, int | None, th.Tensor]]
) -> dict[str, th.Tensor]:
    """The gradient of one ACER update, in float64, from the paper's equations."""
    policy = copy.deepcopy(model.policy)
    policy.load_state_dict(state)
    policy.double()
    batch = _double_batch(batch)
    n_steps, n_seg = batch.rewards.shape
    n_rows = n_steps * n_seg
    c, delta, gamma = model.truncation_clip, model.trust_region_delta, model.gamma
    # preprocess_obs casts Box observations to float32: the features come back to float64 here
    features = policy.extract_features(batch.observations, policy.features_extractor).double()
    latent_pi, latent_vf = policy.mlp_extractor(features)
    out = policy.action_net(latent_pi)
    avg = policy.average_policy
    with th.no_grad():
        avg_features = policy.extract_features(batch.observations[:n_rows], avg.features_extractor).double()
        avg_out = avg.action_net(avg.policy_net(avg_features))

    if isinstance(model.action_space, spaces.Discrete):
        logits = out[:n_rows]
        q_all = policy.critic.q_net(latent_vf)
        values_all = (F.softmax(out, dim=-1) * q_all).sum(-1).detach()
        actions = batch.actions.reshape(n_rows)
        log_mu = batch.behaviour_stats.reshape(n_rows, -1)
        q_taken = q_all[:n_rows].gather(1, actions[:, None]).squeeze(1)
        phi = logits.detach().requires_grad_(True)
        log_pi = F.log_softmax(phi, dim=-1)
        rho_all = (log_pi - log_mu).exp().detach()
        rho = rho_all.gather(1, actions[:, None]).squeeze(1)
        traces = th.clamp(rho, max=1.0).view(n_steps, n_seg)
        q_ret = _segment_targets(
            batch.rewards,
            q_taken.detach().view(n_steps, n_seg),
            values_all[:n_rows].view(n_steps, n_seg),
            values_all[n_rows:],
            traces,
            batch,
            gamma,
        ).reshape(n_rows)
        q_detached = q_all[:n_rows].detach()
        v = values_all[:n_rows]
        pi = log_pi.exp().detach()
        if model.trust_region_space == "probabilities":
            # the paper's discrete example: phi is the probability vector itself, g, k and z live on it
            phi = F.softmax(logits, dim=-1).detach().requires_grad_(True)
            log_pi = th.log(phi)
            stats = F.softmax(logits, dim=-1)
        else:
            stats = logits
        objective = (
            th.clamp(rho, max=c) * log_pi.gather(1, actions[:, None]).squeeze(1) * (q_ret - v)
            + (th.clamp(1.0 - c / rho_all, min=0.0) * pi * log_pi * (q_detached - v[:, None])).sum(-1)
            - model.ent_coef * (log_pi.exp() * log_pi).sum(-1)
        )
        g = th.autograd.grad(objective.sum(), phi, retain_graph=True)[0]
        log_pi_avg = F.log_softmax(avg_out, dim=-1)
        kl = (log_pi_avg.exp() * (log_pi_avg - log_pi)).sum(-1)
        k = th.autograd.grad(kl.sum(), phi)[0]
        critic_loss = 0.5 * ((q_taken - q_ret) ** 2).mean()
    else:
        d = model.action_space.shape[0]
        mean = out[:n_rows]
        log_std_param = policy.log_std
        if policy.learn_std:
            stats = th.cat([mean, log_std_param.expand_as(mean)], dim=-1)
        else:
            stats = mean
        phi = stats.detach().requires_grad_(True)

        def gaussian(statistics: th.Tensor, log_std: th.Tensor) -> Normal:
            if policy.learn_std:
                m, s = statistics[:, :d], statistics[:, d:]
            else:
                m, s = statistics, log_std.expand_as(statistics)
            return Normal(m, s.clamp(-20.0, 2.0).exp())

        dist = gaussian(phi, log_std_param.detach())
        behaviour = batch.behaviour_stats.reshape(n_rows, 2 * d)
        mu = Normal(behaviour[:, :d], behaviour[:, d:].exp())
        actions = batch.actions.reshape(n_rows, d)
        # the draws train() made: the k actions a' ~ pi(.|x_t) first, then the n samples of the stochastic dueling network
        (first_stats, first_n, sampled), (second_stats, second_n, u) = samples
        assert first_n == model.n_correction_samples and second_n == model.n_sdn_samples
        assert sampled.shape == (model.n_correction_samples, n_rows, d)
        th.testing.assert_close(first_stats.double(), phi.detach(), rtol=1e-6, atol=1e-6)
        th.testing.assert_close(second_stats.double(), phi.detach(), rtol=1e-6, atol=1e-6)
        sampled, u = sampled.double(), u.double()

        def advantage(a: th.Tensor) -> th.Tensor:
            return policy.critic.advantage_net(th.cat([latent_vf[:n_rows], a.clamp(-1.0, 1.0)], dim=-1)).squeeze(-1)

        values_all = policy.critic.value_net(latent_vf).squeeze(-1)
        v = values_all[:n_rows]
        mean_u = th.stack([advantage(u[i]) for i in range(u.shape[0])]).mean(0)
        q_tilde_taken = v + advantage(actions) - mean_u
        q_tilde_sampled = [v + advantage(sampled[j]) - mean_u for j in range(sampled.shape[0])]
        log_pi_taken = dist.log_prob(actions).sum(-1)
        rho = (log_pi_taken - mu.log_prob(actions).sum(-1)).exp().detach()
        rho_sampled = [(dist.log_prob(a).sum(-1) - mu.log_prob(a).sum(-1)).exp().detach() for a in sampled]
        targets = dict(
            args=(
                batch.rewards,
                q_tilde_taken.detach().view(n_steps, n_seg),
                v.detach().view(n_steps, n_seg),
                values_all[n_rows:].detach(),
            )
        )
        q_ret = _segment_targets(*targets["args"], th.clamp(rho ** (1.0 / d), max=1.0).view(n_steps, n_seg), batch, gamma)
        q_opc = _segment_targets(*targets["args"], th.ones(n_steps, n_seg, dtype=th.float64), batch, gamma)
        q_ret, q_opc = q_ret.reshape(n_rows), q_opc.reshape(n_rows)
        vd = v.detach()
        objective = (
            th.clamp(rho, max=c) * log_pi_taken * (q_opc - vd)
            # eq. 16's bias correction, averaged over the k draws of a'
            + sum(
                th.clamp(1.0 - c / rho_sampled[j], min=0.0) * (q_tilde_sampled[j].detach() - vd) * dist.log_prob(a).sum(-1)
                for j, a in enumerate(sampled)
            )
            / len(sampled)
            + model.ent_coef * dist.entropy().sum(-1)
        )
        g = th.autograd.grad(objective.sum(), phi)[0]
        phi_k = stats.detach().requires_grad_(True)
        with th.no_grad():
            avg_stats = th.cat([avg_out, avg.log_std.expand_as(avg_out)], dim=-1) if policy.learn_std else avg_out
        kl = kl_divergence(gaussian(avg_stats, avg.log_std), gaussian(phi_k, log_std_param.detach())).sum(-1)
        k = th.autograd.grad(kl.sum(), phi_k)[0]
        value_target = (th.clamp(rho, max=1.0) * (q_ret - q_tilde_taken) + v).detach()  # eq. 14
        critic_loss = 0.5 * (((q_tilde_taken - q_ret) ** 2).mean() + ((v - value_target) ** 2).mean())

    z = _projection(g, k, delta) if model.trust_region else g
    loss = -(z * stats).sum() / n_rows + model.q_coef * critic_loss
    params = [(name, p) for name, p in policy.named_parameters() if p.requires_grad]
    grads = th.autograd.grad(loss, [p for _, p in params], allow_unused=True)
    return {name: th.zeros_like(p) if grad is None else grad for (name, p), grad in zip(params, grads)}


def _perturb(model: ACER) -> None:
    """Move the online policy away from mu and from the average network, so that rho, c and delta all matter."""
    generator = th.Generator().manual_seed(1)
    with th.no_grad():
        for param in model.policy.action_net.parameters():
            param.add_(0.8 * th.randn(param.shape, generator=generator))
        if model.policy.log_std is not None and model.policy.learn_std:
            model.policy.log_std.add_(-0.4)


def _coverage(batches: list[TrajectorySamples]) -> dict[str, int]:
    """Episode ends strictly inside the segments (not at the last step): what makes the recursion's cases show."""
    inner = {"terminated": 0, "truncated": 0}
    for batch in batches:
        inner["terminated"] += int(batch.terminated[:-1].sum())
        inner["truncated"] += int(batch.truncated[:-1].sum())
    return inner


CASES = [
    pytest.param(False, True, "statistics", 1, id="discrete"),
    pytest.param(False, True, "probabilities", 1, id="discrete-probabilities"),
    pytest.param(True, True, "statistics", 1, id="gaussian-learned-std"),
    pytest.param(True, False, "statistics", 1, id="gaussian-fixed-std"),
    pytest.param(True, True, "statistics", 3, id="gaussian-3-correction-samples"),
]


@pytest.mark.parametrize("continuous, learn_std, trust_region_space, n_correction_samples", CASES)
@pytest.mark.parametrize("trust_region", [True, False])
def test_train_gradients_match_the_reference(
    continuous: bool,
    learn_std: bool,
    trust_region_space: str,
    n_correction_samples: int,
    trust_region: bool,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """
    Every update of a ``train()`` call (the on-policy segment, then replayed ones) has the gradient of the paper's
    update: Retrace with min(1, rho) / min(1, rho^(1/d)) traces cut at episode ends, 0 after terminations and V of the
    terminal observation after truncations, eq. 9 / eq. 16 with Q^ret / Q_opc, the entropy in g, the projection on
    k = grad KL[avg || pi] (eq. 12), and the critic loss (eq. 14 with min(1, rho) for the Box value head).
    """
    model = make_model(
        continuous,
        learn_std,
        trust_region=trust_region,
        trust_region_space=trust_region_space,
        replay_ratio=0.0,
        n_correction_samples=n_correction_samples,
    )
    model.learn(120)
    _perturb(model)
    model.replay_ratio = 3.0
    monkeypatch.setattr(np.random, "poisson", lambda lam: 3)
    recorder = Recorder(model, monkeypatch)
    model.train(gradient_steps=1, batch_size=model.batch_size)

    # the on-policy segment first (the newest n_steps steps of every env), then 3 replayed batches
    assert len(recorder.batches) == 4 == len(recorder.grads)
    assert [n for _, n in recorder.latest] == [model.n_steps]
    assert recorder.batches[0] is recorder.latest[0][0]
    assert recorder.batches[1:] == recorder.sampled and recorder.batches[1].rewards.shape == (model.n_steps, 6)
    coverage = _coverage(recorder.batches)
    assert coverage["terminated"] > 0 and coverage["truncated"] > 0, coverage

    # the projection is exercised: it binds on some states of this call, and on none without the trust region
    active = model.logger.name_to_value["train/trust_region_active"]
    assert (0.0 < active < 1.0) if trust_region else active == 0.0, active
    for i, batch in enumerate(recorder.batches):
        samples = recorder.samples[2 * i : 2 * i + 2] if continuous else []
        expected = reference_gradients(model, recorder.states[i], batch, samples)
        assert set(expected) == set(recorder.grads[i])
        for name, grad in expected.items():
            th.testing.assert_close(recorder.grads[i][name].double(), grad, rtol=2e-3, atol=2e-6, msg=f"update {i}: {name}")


def test_the_trust_region_binds_and_shrinks_the_kl(monkeypatch: pytest.MonkeyPatch) -> None:
    """
    With a small delta the projection binds: the step it returns satisfies k . z <= delta in every state, differs
    from g where k . g > delta, and one SGD step with it ends closer (in KL) to the average policy than without it.
    """
    results = {}
    project = acer_module.trust_region_projection
    for trust_region in (True, False):
        policy_kwargs = dict(net_arch=dict(pi=[16], vf=[16]), optimizer_class=th.optim.SGD)
        model = ACER(
            "MlpPolicy",
            make_env(False),
            seed=0,
            policy_kwargs=policy_kwargs,
            **{**WIRING, "replay_ratio": 0.0, "trust_region": trust_region, "learning_rate": 0.05},
        )
        model.learn(60)
        _perturb(model)
        calls: list[tuple[th.Tensor, th.Tensor, float, th.Tensor]] = []

        def spy(g: th.Tensor, k: th.Tensor, delta: float, calls: list = calls) -> th.Tensor:
            z = project(g, k, delta)
            calls.append((g, k, delta, z))
            return z

        monkeypatch.setattr(acer_module, "trust_region_projection", spy)
        batch = model.replay_buffer.latest(model.n_steps)
        model._update(batch)
        n_rows = model.n_steps * model.n_envs
        obs = batch.observations[:n_rows]
        with th.no_grad():
            stats, _ = model.policy.statistics(obs)
            kl = model.policy.distribution.kl(model.policy.average_statistics(obs), stats)
        results[trust_region] = (kl.mean().item(), calls)
    (kl_with, calls), (kl_without, no_calls) = results[True], results[False]
    assert len(calls) == 1 and not no_calls  # trust_region=False never projects
    g, k, delta, z = calls[0]
    assert delta == WIRING["trust_region_delta"]
    binding = (k * g).sum(-1) > delta
    assert binding.sum() >= 2, "the trust region never binds with this delta"
    assert ((k * z).sum(-1) <= delta + 1e-5).all()
    assert not th.allclose(z[binding], g[binding]) and th.equal(z[~binding], g[~binding])
    assert kl_with < kl_without


@pytest.mark.parametrize("continuous", [False, True])
def test_on_policy_update_has_ratio_one(continuous: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """
    The on-policy segment is evaluated with the parameters that acted on it: log rho = 0 on every row, up to the
    float32 rounding of a forward pass over a batch of another size (one ulp of log-probabilities of order 1).
    """
    model = make_model(continuous, replay_ratio=2.0)
    log_ratios = spy_log_ratios(monkeypatch)
    latest = model.replay_buffer.latest
    latest_calls: list[int] = []

    def spy_latest(n_steps: int, env: Any = None) -> TrajectorySamples:
        latest_calls.append(len(log_ratios))
        return latest(n_steps, env)

    monkeypatch.setattr(model.replay_buffer, "latest", spy_latest)
    model.learn(100)
    assert len(latest_calls) == 100 // (model.n_steps * model.n_envs)
    # the log-ratio of the first update after each latest() call is the on-policy one
    for start in latest_calls:
        assert float(log_ratios[start].abs().max()) <= 1e-6, log_ratios[start]
    assert max(float(r.abs().max()) for r in log_ratios) > 0  # replayed segments are off-policy


def test_average_network_is_the_exact_polyak_average(monkeypatch: pytest.MonkeyPatch) -> None:
    """After N updates of learn(), theta_avg = alpha^N theta_avg_0 + sum_i (1 - alpha) alpha^(N-i) theta_i exactly."""
    model = make_model(True, replay_ratio=1.0)
    policy = model.policy
    initial = {key: value.detach().clone().double() for key, value in policy.state_dict().items()}
    recorder = Recorder(model, monkeypatch)
    model.learn(100)
    assert len(recorder.after_step) >= 10
    alpha = model.average_decay
    for key in initial:
        if not key.startswith("average_policy."):
            continue
        online_key = key.replace("average_policy.", "").replace("policy_net.", "mlp_extractor.policy_net.", 1)
        expected = initial[key]
        for state in recorder.after_step:
            expected = alpha * expected + (1.0 - alpha) * state[online_key].double()
        th.testing.assert_close(policy.state_dict()[key].double(), expected, rtol=1e-5, atol=1e-6, msg=key)


@pytest.mark.parametrize("training", [True, False])
def test_vec_normalize_on_policy_ratio(training: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """
    The replay keeps raw observations and normalises them with the current ``VecNormalize`` statistics: the on-policy
    log rho is 0 when the statistics are frozen, and only as large as their drift during a segment when they move.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(make_env(True), gamma=0.9)
    model = make_model(True, replay_ratio=0.0)
    model.set_env(venv)
    model.learn(200)  # statistics warmed up
    venv.training = training
    log_ratios = spy_log_ratios(monkeypatch)
    model.learn(100, reset_num_timesteps=False)
    largest = max(float(r.abs().max()) for r in log_ratios)
    if training:
        assert 1e-6 < largest < 0.05, largest
    else:
        assert largest <= 1e-6, largest


def test_continuous_traces_far_off_policy_have_no_floor(monkeypatch: pytest.MonkeyPatch) -> None:
    """
    Replayed rows with log rho far below -20 (a policy moved far from mu, as on MuJoCo) get the trace
    exp(log rho / d) of their own log-ratio, recomputed here with torch.distributions, not exp(-20 / d).
    """
    model = make_model(True, replay_ratio=0.0)
    model.learn(100)
    with th.no_grad():
        model.policy.action_net.bias.add_(6.0)  # the mean moves by 6 std of mu or more: log rho of -20 and below
    calls: list[tuple[th.Tensor, int, th.Tensor]] = []
    retrace_traces = terms_module.retrace_traces

    def spy(log_ratio: th.Tensor, action_dim: int = 1) -> th.Tensor:
        out = retrace_traces(log_ratio, action_dim)
        calls.append((log_ratio, action_dim, out))
        return out

    monkeypatch.setattr(terms_module, "retrace_traces", spy)
    batch = model.replay_buffer.sample(16, n_steps=model.n_steps)
    n_rows, d = batch.rewards.numel(), 2
    with th.no_grad():  # the policy that the update evaluates, before its optimizer step
        stats, _ = model.policy.statistics(batch.observations)
        mean = stats[:n_rows, :d].double()
        log_std = stats[:n_rows, d:].double()
    model._update(batch)
    _, action_dim, traces = calls[0]
    assert action_dim == d
    actions = batch.actions.reshape(n_rows, d).double()
    behaviour = batch.behaviour_stats.reshape(n_rows, 2 * d).double()
    log_pi = Normal(mean, log_std.exp()).log_prob(actions).sum(-1)
    log_mu = Normal(behaviour[:, :d], behaviour[:, d:].exp()).log_prob(actions).sum(-1)
    log_rho = log_pi - log_mu
    assert (log_rho < -25).sum() >= 5, log_rho.min()
    th.testing.assert_close(traces.double(), th.exp(th.clamp(log_rho / d, max=0.0)), rtol=1e-3, atol=1e-12)

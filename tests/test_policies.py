"""Policy maths against independent references: torch.distributions, and Monte Carlo for the dueling network."""

import copy
from pathlib import Path

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import FakeImageEnv
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.distributions import Categorical, Normal, kl_divergence

from sb3_acer import ACER
from sb3_acer.policies import ACERCnnPolicy, ACERPolicy


def make_policy(action_space: spaces.Space, **kwargs) -> ACERPolicy:
    obs_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    return ACERPolicy(obs_space, action_space, lambda _: 1e-3, net_arch=[8], **kwargs)


def test_discrete_kl_and_entropy_match_torch_distributions() -> None:
    """KL[f(phi_avg) || f(phi)] and the entropy on logits equal torch's Categorical, incl. near-deterministic rows."""
    th.manual_seed(0)
    policy = make_policy(spaces.Discrete(4))
    stats, average = th.randn(32, 4) * 3, th.randn(32, 4) * 3
    stats[0] = th.tensor([40.0, -40.0, 0.0, 0.0])
    expected_kl = kl_divergence(Categorical(logits=average), Categorical(logits=stats))
    th.testing.assert_close(policy.distribution.kl(average, stats), expected_kl, rtol=1e-5, atol=1e-5)
    th.testing.assert_close(policy.distribution.entropy(stats), Categorical(logits=stats).entropy(), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("learn_std", [True, False])
def test_gaussian_kl_entropy_and_log_prob_match_torch_distributions(learn_std: bool) -> None:
    """Box statistics (mean and log-std, or mean with a fixed std): KL summed over dims, entropy, log-density."""
    th.manual_seed(1)
    policy = make_policy(spaces.Box(-1.0, 1.0, (3,), dtype=np.float32), learn_std=learn_std, log_std_init=-0.7)
    n, d = 16, 3
    mean, mean_avg = th.randn(n, d), th.randn(n, d)
    log_std, log_std_avg = (th.randn(n, d) * 0.5, th.randn(n, d) * 0.5) if learn_std else (th.full((n, d), -0.7),) * 2
    stats = th.cat([mean, log_std], -1) if learn_std else mean
    average = th.cat([mean_avg, log_std_avg], -1) if learn_std else mean_avg
    pi, pi_avg = Normal(mean, log_std.exp()), Normal(mean_avg, log_std_avg.exp())
    th.testing.assert_close(policy.distribution.kl(average, stats), kl_divergence(pi_avg, pi).sum(-1), rtol=1e-5, atol=1e-5)
    th.testing.assert_close(policy.distribution.entropy(stats), pi.entropy().sum(-1), rtol=1e-5, atol=1e-5)
    actions = th.randn(n, d) * 2
    th.testing.assert_close(policy.distribution.log_prob(stats, actions), pi.log_prob(actions).sum(-1), rtol=1e-5, atol=1e-5)
    behaviour = th.cat([mean, log_std], -1)
    th.testing.assert_close(
        policy.distribution.behaviour_log_prob(behaviour, actions), pi.log_prob(actions).sum(-1), rtol=1e-5, atol=1e-5
    )


@pytest.mark.parametrize("n_samples", [1, 5])
def test_stochastic_dueling_network_expectation(n_samples: int) -> None:
    """
    Fig. 2: E[Q~(x, a)] = V(x) + A(x, a) - E_{u ~ pi}[A(x, u)]. The reference takes V and A from the heads directly
    and E_pi[A] from an independent Monte Carlo estimate with torch's Normal; Q~ is averaged over many rows of one state.
    """
    th.manual_seed(2)
    policy = make_policy(spaces.Box(-2.0, 3.0, (2,), dtype=np.float32), log_std_init=-0.5)
    rows = 40_000
    obs = th.rand(1, 3).expand(rows, 3)
    with th.no_grad():
        stats, latent = policy.statistics(obs)
        action = th.tensor([[0.3, -1.4]])  # out of bounds on the second dim: A sees it clipped
        samples = policy.distribution.sample(stats, n_samples)
        q_tilde, values = policy.critic(latent, action.expand(rows, 2)[None], samples)
        value = policy.critic.value_net(latent[:1]).squeeze()
        advantage = policy.critic.advantage_net(th.cat([latent[:1], action.clamp(-1, 1)], -1)).squeeze()
        mean, log_std = policy.distribution.mean_log_std(stats[:1])
        u = Normal(mean, log_std.exp()).sample((rows,)).squeeze(1).clamp(-1, 1)
        mean_advantage = policy.critic.advantage_net(th.cat([latent[:1].expand(rows, -1), u], -1)).mean()
    th.testing.assert_close(values, value.expand(rows))
    expected = value + advantage - mean_advantage
    spread = q_tilde[0].std() / rows**0.5
    assert abs(q_tilde[0].mean() - expected) < 5 * spread + 1e-4
    # the sample mean really varies with the draws (n = 1 and 5), so the comparison is not trivially exact
    assert q_tilde[0].std() > 0


@pytest.mark.parametrize("advantage_net_arch", [[], [8, 4]])
def test_dueling_advantages_equal_the_head_on_the_concatenated_input(advantage_net_arch: list[int]) -> None:
    """
    ``A(x, a)`` with the first layer split into its latent and action parts is ``advantage_net`` on ``(latent, a)``
    (the reference builds that input by hand), in value and in the gradients w.r.t. the latent and every parameter.
    """
    th.manual_seed(3)
    policy = make_policy(spaces.Box(-1.0, 1.0, (2,), dtype=np.float32), advantage_net_arch=advantage_net_arch)
    critic = policy.critic
    latent = th.randn(6, 8, requires_grad=True)
    actions = th.rand(3, 6, 2) * 2 - 1  # (k, N, d)

    def gradients(output: th.Tensor) -> list[th.Tensor]:
        weights = th.randn_like(output)  # a random linear functional, so that every output row counts
        return list(th.autograd.grad((output * weights).sum(), [latent, *critic.advantage_net.parameters()]))

    th.manual_seed(4)
    split = critic.advantages(latent, actions)
    split_grads = gradients(split)
    th.manual_seed(4)
    concatenated = critic.advantage_net(th.cat([latent.expand(3, 6, 8), actions], dim=-1)).squeeze(-1)
    reference_grads = gradients(concatenated)
    assert split.shape == (3, 6)
    th.testing.assert_close(split, concatenated)
    for grad, reference in zip(split_grads, reference_grads, strict=True):
        th.testing.assert_close(grad, reference)


def test_list_of_dict_net_arch_is_accepted_with_a_warning() -> None:
    """SB3 < 1.8's ``net_arch=[dict(pi=..., vf=...)]`` builds ``net_arch[0]``, with a deprecation warning, as A2C/PPO do."""
    obs_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    with pytest.warns(DeprecationWarning, match="net_arch"):
        policy = ACERPolicy(obs_space, spaces.Discrete(2), lambda _: 1e-3, net_arch=[dict(pi=[4], vf=[8])])
    assert policy.net_arch == dict(pi=[4], vf=[8])
    assert policy.mlp_extractor.latent_dim_pi == 4 and policy.mlp_extractor.latent_dim_vf == 8


@pytest.mark.parametrize("net_arch", [[dict(pi=[4], vf="x")], [4, "8"], dict(pi=[4], qf=[8]), dict(pi=4), [0], [True]])
def test_bad_net_arch_raises_naming_it(net_arch: object) -> None:
    obs_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    with pytest.raises(ValueError, match="net_arch") as info:
        ACERPolicy(obs_space, spaces.Discrete(2), lambda _: 1e-3, net_arch=net_arch)  # type: ignore[arg-type]
    # the value itself (a list holding a dict is unwrapped first, as above)
    shown = net_arch[0] if isinstance(net_arch, list) and isinstance(net_arch[0], dict) else net_arch
    assert repr(shown) in str(info.value)


class DropoutBatchNormExtractor(BaseFeaturesExtractor):
    """Features with dropout and batch norm, to see what the average network does with them."""

    def __init__(self, observation_space: spaces.Box) -> None:
        super().__init__(observation_space, features_dim=8)
        self.net = nn.Sequential(nn.Linear(3, 8), nn.BatchNorm1d(8), nn.Dropout(0.5))

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.net(observations)


def test_average_network_runs_in_eval_mode_and_averages_batch_norm_statistics() -> None:
    """
    In training mode the online extractor drops units at random; the average network's statistics stay deterministic
    (dropout off), its batch-norm running statistics are not moved by its own forward passes, and the average update
    moves them towards the online ones, like the parameters.
    """
    th.manual_seed(0)
    obs_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    policy = ACERPolicy(
        obs_space, spaces.Discrete(3), lambda _: 1e-3, net_arch=[8], features_extractor_class=DropoutBatchNormExtractor
    )
    policy.set_training_mode(True)
    assert policy.features_extractor.training and not policy.average_policy.training
    assert not any(module.training for module in policy.average_policy.modules())
    obs = th.randn(32, 3)
    first, _ = policy.statistics(obs)
    second, _ = policy.statistics(obs)
    assert not th.allclose(first, second)  # the online extractor does drop out
    average_bn = policy.average_policy.features_extractor.net[1]
    before = average_bn.running_mean.clone()
    averages = [policy.average_statistics(obs) for _ in range(3)]
    assert all(th.equal(averages[0], other) for other in averages[1:])
    assert th.equal(average_bn.running_mean, before)  # its own forward passes do not update it
    policy.train()  # nn.Module.train() reaches the average network too: it stays in eval mode
    assert not policy.average_policy.training
    online_bn = policy.features_extractor.net[1]
    assert not th.allclose(online_bn.running_mean, before)  # the online passes above moved the online statistics
    policy.update_average(0.25)
    th.testing.assert_close(average_bn.running_mean, 0.25 * before + 0.75 * online_bn.running_mean)


def test_nature_cnn_runs_channels_last_with_the_maths_of_the_standard_layout(tmp_path: Path) -> None:
    """
    ``CnnPolicy`` keeps NatureCNN's weights and images in channels-last memory order: its features, gradients, average
    network and saved model are those of the same weights in the standard (N, C, H, W) layout.
    """
    # 3 channels: with one channel both layouts are the same bytes, and the test could not tell them apart
    env = make_vec_env(lambda: FakeImageEnv(screen_height=36, screen_width=36, n_channels=3, discrete=True), n_envs=2)
    kwargs = dict(net_arch=[16], features_extractor_kwargs=dict(features_dim=16))
    model = ACER("CnnPolicy", env, n_steps=4, buffer_size=80, batch_size=2, replay_start=0, policy_kwargs=kwargs, seed=0)
    model.learn(24)  # updates with fused Adam and Polyak averaging on the channels-last weights
    policy = model.policy
    assert isinstance(policy, ACERCnnPolicy) and policy.channels_last and model._n_updates > 2
    for extractor in (policy.features_extractor, policy.average_policy.features_extractor):
        convs = [m for m in extractor.modules() if isinstance(m, nn.Conv2d)]
        assert convs and all(c.weight.is_contiguous(memory_format=th.channels_last) for c in convs)
        assert not any(c.weight.is_contiguous() for c in convs)

    policy.observation_space.seed(0)  # the same images every run
    obs = th.as_tensor(np.stack([policy.observation_space.sample() for _ in range(5)]))  # (5, 3, 36, 36) uint8
    assert policy._preprocess(obs).is_contiguous(memory_format=th.channels_last)
    reference = copy.deepcopy(policy.features_extractor).to(memory_format=th.contiguous_format)
    standard = preprocess_obs(obs, policy.observation_space).contiguous()
    features, expected = policy.extract_features(obs, policy.features_extractor), reference(standard)
    th.testing.assert_close(features, expected, rtol=1e-5, atol=1e-5)
    policy.zero_grad(set_to_none=True)  # the last update's gradients
    reference.zero_grad(set_to_none=True)
    features.square().sum().backward()
    expected.square().sum().backward()
    for param, ref in zip(policy.features_extractor.parameters(), reference.parameters(), strict=True):
        assert param.grad is not None and ref.grad is not None
        # float32 sums in another order: 1e-5 absolute (a wrong layout is off by the gradient's own size)
        th.testing.assert_close(param.grad, ref.grad, rtol=1e-4, atol=1e-5)
    average = policy.average_policy.features_extractor
    average_reference = copy.deepcopy(average).to(memory_format=th.contiguous_format)
    th.testing.assert_close(policy.extract_features(obs, average), average_reference(standard), rtol=1e-5, atol=1e-5)

    model.save(tmp_path / "model.zip")
    loaded = ACER.load(tmp_path / "model.zip")
    assert loaded.policy.channels_last
    for name, value in policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[name], value, rtol=0, atol=0, msg=name)
    th.testing.assert_close(loaded.policy.statistics(obs)[0], policy.statistics(obs)[0], rtol=0, atol=0)


def _image_env() -> object:
    return make_vec_env(lambda: FakeImageEnv(screen_height=36, screen_width=36, n_channels=1, discrete=True), n_envs=2)


def test_separate_critic_features_extractor_takes_the_critic_gradient(tmp_path: Path) -> None:
    """
    ``share_features_extractor=False``: the critic reads its own extractor. A loss on the critic's output moves only
    that extractor, one on the statistics only the policy's; with the default both reach the one extractor.
    """
    kwargs = dict(net_arch=[16], features_extractor_kwargs=dict(features_dim=16))
    shared = ACER("CnnPolicy", _image_env(), n_steps=4, replay_start=0, policy_kwargs=kwargs, seed=0).policy
    assert shared.vf_features_extractor is None
    assert not any(name.startswith("vf_features_extractor") for name in shared.state_dict())
    model = ACER(
        "CnnPolicy",
        _image_env(),
        n_steps=4,
        buffer_size=80,
        batch_size=2,
        replay_start=0,
        policy_kwargs=dict(share_features_extractor=False, **kwargs),
        seed=0,
    )
    policy = model.policy
    assert policy.vf_features_extractor is not None and policy.vf_features_extractor is not policy.features_extractor
    convs = [m for m in policy.vf_features_extractor.modules() if isinstance(m, nn.Conv2d)]
    assert convs and all(c.weight.is_contiguous(memory_format=th.channels_last) for c in convs)
    # the optimizer steps the critic's extractor too
    optimized = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    assert all(id(p) in optimized for p in policy.vf_features_extractor.parameters())

    policy.observation_space.seed(0)
    obs = th.as_tensor(np.stack([policy.observation_space.sample() for _ in range(4)]))
    for loss_of, moved, still in (
        (lambda stats, latent: policy.critic(latent).sum(), policy.vf_features_extractor, policy.features_extractor),
        (lambda stats, latent: stats.square().sum(), policy.features_extractor, policy.vf_features_extractor),
    ):
        policy.zero_grad(set_to_none=True)
        loss_of(*policy.statistics(obs)).backward()
        assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in moved.parameters())
        assert all(p.grad is None for p in still.parameters())
    policy.zero_grad(set_to_none=True)
    _, latent = shared.statistics(obs)
    shared.critic(latent).sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in shared.features_extractor.parameters())

    model.learn(24)
    model.save(tmp_path / "model.zip")
    loaded = ACER.load(tmp_path / "model.zip")
    assert loaded.policy.share_features_extractor is False and loaded.policy.vf_features_extractor is not None
    for name, value in policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[name], value, rtol=0, atol=0, msg=name)
    th.testing.assert_close(loaded.policy.statistics(obs)[1], policy.statistics(obs)[1], rtol=0, atol=0)
    policy.save(tmp_path / "policy.pth")  # SB3's policy-only save: rebuilt from the constructor parameters
    alone = ACERCnnPolicy.load(tmp_path / "policy.pth")
    assert alone.share_features_extractor is False and alone.vf_features_extractor is not None
    th.testing.assert_close(alone.statistics(obs)[1], policy.statistics(obs)[1], rtol=0, atol=0)


@pytest.mark.parametrize("policy", ["MlpLstmPolicy", "CnnLstmPolicy"])
def test_lstm_policies_refuse_a_separate_critic_extractor(policy: str) -> None:
    env = _image_env() if policy.startswith("Cnn") else "CartPole-v1"
    with pytest.raises(ValueError, match="share_features_extractor=False: LSTM policies"):
        ACER(policy, env, n_steps=4, policy_kwargs=dict(share_features_extractor=False))


def test_share_features_extractor_must_be_a_bool() -> None:
    with pytest.raises(ValueError, match="share_features_extractor must be a bool, got 'no'"):
        make_policy(spaces.Discrete(2), share_features_extractor="no")

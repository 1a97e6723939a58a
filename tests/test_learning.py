"""ACER learns SB3's identity environments (discrete and Box) within a short budget."""

from typing import Any

import gymnasium as gym
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import IdentityEnv, IdentityEnvBox
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_acer import ACER

#: Settings that learn both identity tasks in a few thousand steps (measured: 12 of 12 seeds reach 100)
IDENTITY_KWARGS: dict[str, Any] = dict(
    n_steps=5,
    buffer_size=2000,
    batch_size=16,
    replay_start=100,
    learning_rate=3e-3,
    gamma=0.5,
    policy_kwargs=dict(net_arch=[16]),
)


@pytest.mark.parametrize(
    "make_env, total_timesteps",
    [
        (lambda: IdentityEnv(4), 1500),  # 2 s on one core
        (lambda: IdentityEnvBox(eps=0.5), 2000),  # 4 s on one core
    ],
    ids=["discrete", "box"],
)
def test_identity(make_env: Any, total_timesteps: int) -> None:
    env = make_vec_env(make_env, n_envs=4, seed=0)
    model = ACER("MlpPolicy", env, seed=0, **IDENTITY_KWARGS)
    eval_env: gym.Env = Monitor(make_env())
    eval_env.reset(seed=1)
    before, _ = evaluate_policy(model, eval_env, n_eval_episodes=5)
    assert before < 70  # the task is not solved by the initial policy
    model.learn(total_timesteps)
    mean_reward, _ = evaluate_policy(model, eval_env, n_eval_episodes=5)
    assert mean_reward >= 90, mean_reward  # episodes of 100 steps, reward 1 per correct action

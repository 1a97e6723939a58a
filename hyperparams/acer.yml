# ACER hyperparameters in RL Baselines3 Zoo format (read by scripts/train.py).
#
# Nothing here is tuned yet: an entry is to be marked as tuned, with the score measured and its
# budget, only once it was measured. Keys not given take the ACER defaults: learning_rate 7e-4,
# n_steps 20, buffer_size 20000 (transitions over all envs), batch_size 16 (segments of n_steps
# steps), replay_ratio 4, replay_start 1000 (env steps), gamma 0.99, ent_coef 0.01, q_coef 0.5,
# max_grad_norm 10, truncation_clip (c) 10, trust_region True, trust_region_delta 1,
# average_decay (alpha) 0.99, n_sdn_samples 5.
#
# Updates per env step = (1 + replay_ratio) / (n_envs * n_steps): the quick trials on CartPole and
# Pendulum (DESIGN.md) found that this ratio, and a replay buffer much smaller than the run,
# decide most of the result.

# ---------------------------------------------------------------- discrete actions

# untuned starting point
CartPole-v1:
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 20000
  replay_ratio: 4
  replay_start: 500

# untuned starting point
Acrobot-v1:
  n_envs: 8
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 20000
  replay_ratio: 4
  replay_start: 1000

# untuned starting point
LunarLander-v3:
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 50000
  replay_ratio: 4
  replay_start: 1000
  gamma: 0.99
  ent_coef: 0.01
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# untuned starting point (sparse reward: exploration is the problem, observations normalised)
MountainCar-v0:
  normalize: true
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 50000
  replay_ratio: 4
  replay_start: 1000
  ent_coef: 0.01

# untuned starting point
# The paper's Atari settings (k = 20 steps, replay ratio 4, c = 10, delta = 1, alpha = 0.99,
# entropy 0.01, RMSProp, linearly decayed learning rate 7e-4, 16 actors) with the replay scaled
# down: the paper keeps 50000 frames per actor (800k in all); here 100000 transitions over the
# 16 envs (6250 per env). Observations are stored as uint8 stacks of 4x84x84, about 28 KB a
# transition, so this buffer is about 2.8 GB: lower buffer_size on a small machine.
atari:
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnPolicy'
  n_envs: 16
  n_timesteps: !!float 1e7
  n_steps: 20
  buffer_size: 100000
  batch_size: 16
  replay_ratio: 4
  replay_start: 20000
  learning_rate: lin_7e-4
  gamma: 0.99
  ent_coef: 0.01
  q_coef: 0.5
  max_grad_norm: 10.0
  truncation_clip: 10.0
  trust_region: true
  trust_region_delta: 1.0
  average_decay: 0.99
  policy_kwargs: "dict(optimizer_class=RMSpropTFLike, optimizer_kwargs=dict(alpha=0.99, eps=1e-5))"

# ---------------------------------------------------------------- continuous actions (Box)

# untuned starting point
Pendulum-v1:
  n_envs: 2
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 20000
  batch_size: 16
  replay_ratio: 8
  gamma: 0.95

# untuned starting point
LunarLanderContinuous-v3:
  n_envs: 2
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 50000
  batch_size: 16
  replay_ratio: 8
  replay_start: 1000
  gamma: 0.99
  ent_coef: 0.001
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-0.5)"

# untuned starting point (the MuJoCo entries share these settings)
HalfCheetah-v5: &mujoco-defaults
  n_envs: 2
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 100000
  batch_size: 16
  replay_ratio: 8
  replay_start: 10000
  gamma: 0.99
  ent_coef: 0.001
  learning_rate: !!float 3e-4
  truncation_clip: 5.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-0.5)"

# untuned starting point
Hopper-v5:
  <<: *mujoco-defaults

# untuned starting point
Walker2d-v5:
  <<: *mujoco-defaults

# untuned starting point
Ant-v5:
  <<: *mujoco-defaults

# untuned starting point
Humanoid-v5:
  <<: *mujoco-defaults
  n_timesteps: !!float 2e6

# untuned starting point
# gymnasium-robotics maze, Dict observations (observation, achieved_goal, desired_goal).
# scripts/train.py imports gymnasium_robotics when this env is asked for (as --gym-packages
# gymnasium_robotics would). The reward is sparse (1 at the goal) and, with the default
# continuing_task=True, the episode goes on after reaching it; "success" is logged by Monitor.
PointMaze_UMaze-v3:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: 'MultiInputPolicy'
  n_steps: 5
  buffer_size: 50000
  batch_size: 16
  replay_ratio: 8
  replay_start: 1000
  gamma: 0.99
  ent_coef: 0.001
  monitor_kwargs: "dict(info_keywords=('success',))"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-0.5)"

atari:
  batch_size: 16
  buffer_size: 100000
  ent_coef: 0.01
  env_wrapper:
  - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  gamma: 0.99
  learning_rate: 0.00025
  n_envs: 4
  n_steps: 20
  n_timesteps: 100000.0
  policy: CnnPolicy
  replay_ratio: 8
  replay_start: 1600
  trust_region: false

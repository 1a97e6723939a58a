CartPole-v1:
  buffer_size: 10000
  learning_rate: 0.001
  n_envs: 8
  n_steps: 5
  n_timesteps: 100000.0
  policy: MlpPolicy
  replay_ratio: 8
  replay_start: 500
  trust_region: false

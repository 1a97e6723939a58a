CartPoleNoVel-v1:
  normalize: true
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: lin_1e-3
  n_steps: 5
  buffer_size: 10000
  replay_ratio: 8
  replay_start: 500

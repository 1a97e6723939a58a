# The fixed-std variant of the MuJoCo entries of hyperparams/acer.yml: a Gaussian with a fixed std of 0.3
# (learn_std=False, log_std_init=-1.2), every other setting as the entry had it. HalfCheetah-v5's entry in
# hyperparams/acer.yml is now this one; Ant-v5's keeps the learned std.
HalfCheetah-v5:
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
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.2, learn_std=False)"

Ant-v5:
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
  normalize: true
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.2, learn_std=False)"

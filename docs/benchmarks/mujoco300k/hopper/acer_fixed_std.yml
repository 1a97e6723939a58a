# The Hopper-v5 entry of hyperparams/acer.yml (normalised observations and rewards) with HalfCheetah's fixed std of
# 0.3 (log_std_init=-1.2, learn_std=False) in place of the learned std from exp(-1), which grows to 2.8 on Hopper, so
# that most sampled actions are clipped at the bounds while the evaluation plays the mean.
Hopper-v5:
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

# Ant-v5's entry of hyperparams/acer.yml (learned std from exp(-1), ent_coef 0.001, normalised observations and
# rewards) with a third of its learning rate (1e-4 instead of 3e-4): whether the collapse after the early peak, with a
# KL to the average policy near 1, comes from steps too large for the policy.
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
  learning_rate: !!float 1e-4
  truncation_clip: 5.0
  normalize: true
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.0)"

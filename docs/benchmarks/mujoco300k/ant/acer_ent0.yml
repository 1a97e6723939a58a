# Ant-v5's entry of hyperparams/acer.yml (learned std from exp(-1)) without the entropy bonus (ent_coef 0): whether
# the growth of the learned std, and the collapse of the entry's run, come from the entropy bonus.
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
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  truncation_clip: 5.0
  normalize: true
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.0)"

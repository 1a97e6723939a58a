# The Ant-v5 entry of hyperparams/acer.yml (normalised observations and rewards, log_std_init=-1.0, learning rate 1e-4)
# with the trust region off, every other setting as the entry has it: the projection binds on 17-19% of Ant's states;
# does it help or hold it back?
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
  trust_region: false
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.0)"

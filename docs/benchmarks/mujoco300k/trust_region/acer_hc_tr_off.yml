# The HalfCheetah-v5 entry of hyperparams/acer.yml (fixed std 0.3) with the trust region off, every other setting as
# the entry has it: does the projection, which binds on 22-24% of HalfCheetah's states, help or hold it back?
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
  trust_region: false
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.2, learn_std=False)"

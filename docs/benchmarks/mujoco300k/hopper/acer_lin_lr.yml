# The Hopper-v5 entry of hyperparams/acer.yml (normalised observations and rewards, learned std from -1.0, trust region
# on) with its learning rate decayed linearly to 0 over the run (lin_3e-4) instead of held at 3e-4, every other
# setting as the entry has it. On HalfCheetah-v5 the decayed rate lifted seed 1 from 3309 to 5578: does it carry over?
# Answered on seeds 0-2 (3174 / 3445 / 1985, 2868 +- 634, against 2581 / 1765 / 1613, 1986 +- 425 with the constant
# rate): the entry now carries this rate, with n_timesteps 3e5 so that the zoo's schedule spans the 300k steps measured
# here. This file stays as the one the runs used (scripts/benchmark.py --timesteps 300000 sets their budget).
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
  learning_rate: lin_3e-4
  truncation_clip: 5.0
  normalize: true
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.0)"

# The HalfCheetah-v5 entry of hyperparams/acer.yml (fixed std 0.3, trust region off, lin_3e-4) with 32 segments per
# replayed update instead of 16, every other setting as the entry has it. A decay from twice the rate did worse (the
# policy drifted from its average five times as far), so the step size is kept and the gradient's variance is halved: a
# replayed update now averages over 160 states instead of 80 (SAC, at 8054, averages over 256 on every step). Does the
# larger batch close part of the gap to SAC?
# Answered on seed 0: no. 4746, against 6177 with 16 segments on the same seed; the training return stalled between
# 150k and 250k steps (3583 and 3817, against 3612 and 4928), and the KL to the average policy was a quarter of the
# entry's (0.27 against 1.09 on average). The entry keeps batch_size 16.
HalfCheetah-v5:
  n_envs: 2
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 100000
  batch_size: 32
  replay_ratio: 8
  replay_start: 10000
  gamma: 0.99
  ent_coef: 0.001
  learning_rate: lin_3e-4
  truncation_clip: 5.0
  trust_region: false
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.2, learn_std=False)"

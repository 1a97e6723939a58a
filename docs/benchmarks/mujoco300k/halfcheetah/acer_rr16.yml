# The HalfCheetah-v5 entry of hyperparams/acer.yml (fixed std 0.3, trust region off, lin_3e-4) with 16 replayed updates
# per on-policy update instead of 8 (Poisson means), every other setting as the entry has it. Twice the batch (32
# segments) did worse, so this keeps each update's 80 states and doubles how many updates there are: 0.8 replayed
# updates per env step become 1.6 (SAC, at 8054, makes one update per env step, over 256 states). Does a higher replay
# ratio close part of the gap to SAC?
# Answered on seed 0: no. 5666, against 6177 with 8 replayed updates on the same seed (0.70x SAC). The training return
# was ahead up to 150k steps (4077 against 3612) and behind from about 200k (4465 against 4983 at 225k); the KL to the
# average policy was 0.42 against 1.09, at 0.62x the entry's steps/s. The entry keeps replay_ratio 8.
HalfCheetah-v5:
  n_envs: 2
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 100000
  batch_size: 16
  replay_ratio: 16
  replay_start: 10000
  gamma: 0.99
  ent_coef: 0.001
  learning_rate: lin_3e-4
  truncation_clip: 5.0
  trust_region: false
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.2, learn_std=False)"

# The HalfCheetah-v5 entry of hyperparams/acer.yml (fixed std 0.3, trust region off, lin_3e-4) with the bias
# correction of eq. 16 averaged over 5 actions drawn from pi per state (n_correction_samples: 5) instead of the
# paper's one, every other setting as the entry has it. On the entry's runs the mean truncated weight min(c, rho) of
# the replayed states is about 0.13 for most of the run: their policy gradient comes mostly from the correction term,
# a one-draw score-function estimate with the dueling network's Q~. Does an estimate with 5 times less variance from
# that draw close part of the gap to SAC?
# Answered on seed 0: no, far from it. The training return stalled between 840 and 1240 from 50k to 145k steps, where
# each of the entry's seeds was above 3100 at 125k; the run was stopped at 145k steps, without a final evaluation. The
# entry keeps one draw.
HalfCheetah-v5:
  n_envs: 2
  n_timesteps: !!float 3e5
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
  trust_region: false
  n_correction_samples: 5
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.2, learn_std=False)"

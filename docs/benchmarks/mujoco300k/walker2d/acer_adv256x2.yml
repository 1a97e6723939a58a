# The Walker2d-v5 entry of hyperparams/acer.yml (normalised observations and rewards, learned std from -1.0, trust
# region on, lin_3e-4) with a second hidden layer in the advantage head (advantage_net_arch=[256, 256] instead of
# [256]), every other setting as the entry has it. On HalfCheetah-v5 the deeper head scored 7402 and 6351 against the
# entry's 6177 and 5578 on seeds 0 and 1: does it carry over to a task whose entry learns its std, keeps the trust
# region and normalises, against the entry's 3982 on seed 0 (SAC 4045)?
# Answered on seed 0: no. 891 +- 919 (below PPO's mean of 1120), against 3982 with one hidden layer; the training
# return is behind the entry's at every 25k mark (1077 against 3037 at 300k), with the KL to the average, the
# truncated weight and the trust region's binding close to the entry's. The Walker2d-v5 entry keeps [256].
Walker2d-v5:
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
  normalize: true
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256, 256], log_std_init=-1.0)"

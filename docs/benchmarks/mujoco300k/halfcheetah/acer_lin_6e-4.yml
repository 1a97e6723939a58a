# The HalfCheetah-v5 entry of hyperparams/acer.yml (fixed std 0.3, trust region off, the learning rate decayed
# linearly to 0) starting its decay from 6e-4 instead of 3e-4, every other setting as the entry has it. With lin_3e-4
# the training return at 75k steps was 1138-3615 over the seeds against SAC's 3921, and the gap stayed to the end
# (5677 against 8054): is the first part of the run held back by its step size, now that the decay keeps the late
# steps small? (A constant rate above 3e-4 was worse in the Optuna study at 60k steps: 4.9e-4 and 7.9e-4.)
# Answered on seeds 0 and 1: no. 1916 and 4965, against 6177 and 5578 with lin_3e-4 on the same seeds; the KL to the
# average policy was 5.6 and 6.5 on average (1.1 and 1.3 with lin_3e-4). The entry keeps lin_3e-4.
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
  learning_rate: lin_6e-4
  truncation_clip: 5.0
  trust_region: false
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.2, learn_std=False)"

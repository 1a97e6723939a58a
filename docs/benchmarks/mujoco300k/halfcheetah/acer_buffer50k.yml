# The HalfCheetah-v5 entry of hyperparams/acer.yml (fixed std 0.3, trust region off, lin_3e-4) with a replay of 50,000
# transitions instead of 100,000, every other setting as the entry has it. On the entry's runs the mean truncated
# weight min(c, rho) stays at 0.13-0.15 until 150k-200k steps: most replayed actions are far from what the current
# policy would take, and their gradient comes mostly from the bias-correction term. Half the buffer replays steps half
# as old. Does fresher replay close part of the gap to SAC (8137 over 2 seeds)?
# Answered on seeds 0 and 1: no. 1455 and 4896, against 6177 and 5578 with the 100,000-step buffer on the same seeds.
# The truncated weight rose as meant (seed 0: 0.30 at 15k-30k steps and 0.71 over the run, against 0.31), but
# seed 0's training return stayed between 960 and 1270 from 75k steps, with a KL to the average of 0.28 against
# 1.09. The entry keeps buffer_size 100000.
HalfCheetah-v5:
  n_envs: 2
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 50000
  batch_size: 16
  replay_ratio: 8
  replay_start: 10000
  gamma: 0.99
  ent_coef: 0.001
  learning_rate: lin_3e-4
  truncation_clip: 5.0
  trust_region: false
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.2, learn_std=False)"

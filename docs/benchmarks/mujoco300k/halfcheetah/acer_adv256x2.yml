# The HalfCheetah-v5 entry of hyperparams/acer.yml (fixed std 0.3, trust region off, lin_3e-4) with a second hidden
# layer in the advantage head (advantage_net_arch=[256, 256] instead of [256]), every other setting as the entry has
# it. On the entry's runs the mean truncated weight min(c, rho) stays at 0.13-0.15 until 150k-200k steps, so the
# policy's gradient comes mostly from the bias-correction term, whose weight is Q~(x, a') - V(x) = A(x, a') minus the
# mean of A over the SDN samples: the action enters the critic only through the advantage head, one hidden layer of
# 256 on (critic latent, action), where SAC's critics have two on (observation, action). Does a deeper advantage head
# close part of the gap to SAC (8137 over 2 seeds)?
# Answered on seeds 0-2: yes, on each. 7402, 6351 and 5997 (6583 +- 597, 0.81x SAC), against 6177, 5578 and 5277
# with one hidden layer on the same seeds (5677 +- 374, 0.70x); ahead in training at every 25k mark from 50k steps
# on each seed (75k: 3393, 3396 and 3850 against 1930, 1138 and 3615), Q^ret 446, 431 and 411 against 334, 329 and
# 375, the truncated weight and the KL close to the entry's. A replayed update takes 1.33x the CPU time of the
# entry's. The entry now has this head; this file stays as the one the runs used.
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
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256, 256], log_std_init=-1.2, learn_std=False)"

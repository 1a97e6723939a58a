# The first atari entry of hyperparams/acer_atari100k.yml (n_steps 20; the trust region on the probability vector) with
# delta = 0.1 instead of 1, every other setting as the entry has it. With delta = 1 the projection binds on 4-8% of the
# states and the KL to the average policy is about half of what it is without the trust region. Does a ten times tighter
# region bind more, hold the policy nearer its average, and change the score? Answered on Breakout, seeds 0-2
# (docs/benchmarks/trust_region.md): it binds on 39% of the states against 8%, the KL to the average is 0.74x the
# entry's, and the score does not follow: 17.1 against 18.7 (15.4 without the trust region; per seed 14.6 / 20.6 / 16.1,
# not significant). The entry keeps delta = 1. On Qbert, seeds 0-2: 485.6 greedy against the entry's 271.7 and 359.2
# without the trust region (per seed 441.7 / 673.3 / 341.7, ahead of the entry on each; paired t 2.6, not significant);
# the last 10 training games 485.0 against 493.3; binding on 45% of the states against 17%, the KL 0.82x the entry's.
# Over the two games the entry's mean human-normalised score is higher (0.299 against 0.279), and the entry keeps delta
# = 1.
atari:
  batch_size: 16
  buffer_size: 100000
  ent_coef: 0.01
  env_wrapper:
  - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  gamma: 0.99
  learning_rate: 0.00025
  n_envs: 4
  n_steps: 20
  n_timesteps: 100000.0
  policy: CnnPolicy
  replay_ratio: 8
  replay_start: 1600
  trust_region: true
  trust_region_space: probabilities
  trust_region_delta: 0.1

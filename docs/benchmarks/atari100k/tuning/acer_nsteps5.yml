# The first atari entry (n_steps 20, tuning/acer_nsteps20.yml) with segments of 5 steps (n_steps 5), every other setting
# as that entry has it: the trial that became the atari entry of hyperparams/acer_atari100k.yml. Both replay the same
# number of states per env step (entry: 80 on-policy + 8 x 16 x 20 = 2,640 per 80 env steps; this: 20 + 8 x 16 x 5 = 660
# per 20 env steps; 33 each), but this takes four times as many optimiser steps (9 per 20 env steps instead of 9 per
# 80), each on 16 segments of 5 steps. Batch 4 with replay ratio 32 took as many steps, each on 4 segments of 20, and
# stalled on Breakout (12.7 against the entry's 20.6 on seed 0): with as many steps as that, but over 16 places in the
# replay instead of 4, does ACER gain from the steps?
atari:
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnPolicy'
  n_envs: 4
  n_timesteps: !!float 1e5
  n_steps: 5
  buffer_size: 100000
  batch_size: 16
  replay_ratio: 8
  replay_start: 1600
  trust_region_space: probabilities
  learning_rate: !!float 2.5e-4
  gamma: 0.99
  ent_coef: 0.01

# The atari entry of hyperparams/acer_atari100k.yml (n_steps 5, batch 16) with a replay ratio of 4 instead of 8,
# every other setting as the entry has it. It replays about half as many states per env step (17 against the entry's
# 33: 20 on-policy + 4 x 16 x 5 replayed per 20 env steps, on average) in 5 optimiser steps per rollout on average
# (1 + Poisson(4)) instead of 9, each on 16 segments of 5 steps: does the entry gain from the replay it has?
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
  replay_ratio: 4
  replay_start: 1600
  trust_region_space: probabilities
  learning_rate: !!float 2.5e-4
  gamma: 0.99
  ent_coef: 0.01

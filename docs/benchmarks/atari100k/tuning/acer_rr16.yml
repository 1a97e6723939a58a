# The atari entry of hyperparams/acer_atari100k.yml (n_steps 5, batch 16) with a replay ratio of 16 instead of 8,
# every other setting as the entry has it. It replays twice as many states per env step (65 against the entry's 33:
# 20 on-policy + 16 x 16 x 5 replayed per 20 env steps, on average) in 17 optimiser steps per rollout on average
# (1 + Poisson(16)) instead of 9, each on 16 segments of 5 steps. DQN with the data-efficient schedule replays about 32
# states per env step, as the entry does: does ACER gain from replaying more?
# Measured, seed 0 (docs/benchmarks/atari100k.md, "Tuning: what was tried"): Breakout 13.0 and MsPacman 518.0 greedy
# against the entry's 25.8 and 686.3 (16.5 and 770.0 sampled against 17.7 and 657.0); the entry keeps replay ratio 8.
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
  replay_ratio: 16
  replay_start: 1600
  trust_region_space: probabilities
  learning_rate: !!float 2.5e-4
  gamma: 0.99
  ent_coef: 0.01

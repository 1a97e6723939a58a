# The first atari entry (n_steps 20, tuning/acer_nsteps20.yml) with replayed batches of 4 segments instead of 16 and a
# replay ratio of 32 instead of 8, every other setting as the entry has it. Both replay the same number of states per
# rollout (80 on-policy + 8 x 320 = 80 + 32 x 80 = 2,640), but this takes 33 optimiser steps per rollout instead of 9.
# SB3's DQN with the data-efficient schedule (one update of 32 transitions per env step: about 98k updates) scored 25.6
# on Breakout (seed 0), against the entry's 18.7 (seeds 0-2) with about 11k: is it the number of steps that ACER
# lacks?
atari:
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnPolicy'
  n_envs: 4
  n_timesteps: !!float 1e5
  n_steps: 20
  buffer_size: 100000
  batch_size: 4
  replay_ratio: 32
  replay_start: 1600
  trust_region_space: probabilities
  learning_rate: !!float 2.5e-4
  gamma: 0.99
  ent_coef: 0.01

# SB3 PPO for Atari 100k with more, smaller updates than the RL Zoo's `atari` entry of ppo.yml, which the protocol's
# PPO column uses and which is made for 10M steps. This file keeps that entry's network, learning rate and clip
# schedules, entropy bonus, 8 envs and 4 epochs, and collects 32 steps per env between updates instead of 128, in
# minibatches of 64 instead of 256: each transition is still trained on 4 times, and the policy takes 4 times as many
# optimiser steps per env step (16 per 256 transitions against 16 per 1024). Untuned.
# The question: is ACER ahead of PPO at 100k steps only because the zoo's PPO settings are made for 10M?
# Answered on seed 0 of the five games (docs/benchmarks/atari100k.md): no. Greedy -20.3, 3.0, -42.5, 60.0 and
# 125.0 (Pong, Breakout, Boxing, MsPacman, Qbert), against the zoo entry's seed 0 -21.0, 2.1, -28.2, 210.0 and
# 250.0 and ACER's 3-seed means -19.4, 18.7, -3.3, 349.8 and 271.7.
#
#   python scripts/benchmark.py --protocol atari100k --algos ppo --seeds 0 --workers 1 --stochastic-eval \
#       --peer-yml ppo=docs/benchmarks/atari100k/peers/ppo_more_updates.yml --out runs/ppo_more_updates_s0

atari:
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnPolicy'
  n_envs: 8
  n_steps: 32
  n_epochs: 4
  batch_size: 64
  n_timesteps: !!float 1e5
  learning_rate: lin_2.5e-4
  clip_range: lin_0.1
  vf_coef: 0.5
  ent_coef: 0.01

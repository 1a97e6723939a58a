# The atari entry of hyperparams/acer_atari100k.yml (n_steps 5, batch 16, replay ratio 8, trust_region_delta 0.1) with
# twice its learning rate: 5e-4 instead of 2.5e-4, every other setting as the entry has it. Each change alone was ahead
# on Breakout's seed 0 (delta 0.1: 25.8, learning_rate 5e-4: 20.0, against 17.3), and the entry's gap to DQN is in how
# fast it learns, largest on MsPacman and Qbert. With the tighter trust region holding each update near the average
# policy, does a larger step learn faster without losing stability?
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
  trust_region_delta: 0.1
  learning_rate: !!float 5e-4
  gamma: 0.99
  ent_coef: 0.01

# The atari entry of hyperparams/acer_atari100k.yml (n_steps 5, batch 16, replay ratio 8) with twice its learning
# rate: 5e-4 instead of 2.5e-4, every other setting as the entry has it. DQN's training games on Breakout rise from 1.2
# to 18.1 between 12.5k and 37.5k steps and stay there; the entry's climb steadily and reach 13.8 at 100k steps (mean
# of three seeds). Does ACER learn faster with a larger step, or does it lose stability?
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
  learning_rate: !!float 5e-4
  gamma: 0.99
  ent_coef: 0.01

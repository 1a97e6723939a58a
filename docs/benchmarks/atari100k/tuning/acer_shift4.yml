# The atari entry of hyperparams/acer_atari100k.yml (n_steps 5, batch 16, replay ratio 8) with DrQ's image
# augmentation on the replayed segments: each stacked frame of a replayed observation shifted by up to 4 pixels on each
# axis, its border repeated (random_shift: 4, the pad DrQ and DrQ(eps) use on 84 x 84 frames), every other setting as
# the entry has it. The on-policy update, acting and evaluation see the frames as they are. DrQ(eps) is DQN with this
# augmentation, and its published Atari 100k scores are far above DQN's: does ACER gain from it too?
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
  random_shift: 4
  trust_region_space: probabilities
  learning_rate: !!float 2.5e-4
  gamma: 0.99
  ent_coef: 0.01

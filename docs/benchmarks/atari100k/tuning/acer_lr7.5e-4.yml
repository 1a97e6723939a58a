# The first atari entry (n_steps 20, tuning/acer_nsteps20.yml) with three times its learning rate (7.5e-4 instead of
# 2.5e-4), every other setting as the entry has it. On Pong the entry's policy barely moves from uniform play in 100k
# steps (entropy 1.74 of 1.79, KL to the average policy 0.002, gradient norm 0.3, far below the clip at 10): are its
# steps too small?
atari:
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnPolicy'
  n_envs: 4
  n_timesteps: !!float 1e5
  n_steps: 20
  buffer_size: 100000
  batch_size: 16
  replay_ratio: 8
  replay_start: 1600
  trust_region_space: probabilities
  learning_rate: !!float 7.5e-4
  gamma: 0.99
  ent_coef: 0.01

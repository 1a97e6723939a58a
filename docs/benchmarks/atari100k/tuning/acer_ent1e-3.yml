# The first atari entry (n_steps 20, tuning/acer_nsteps20.yml) with a tenth of its entropy bonus (ent_coef 0.001 instead
# of 0.01), every other setting as the entry has it. On Pong the entry's policy stays at the entropy of uniform play
# (1.77 of 1.79) for the whole 100k steps: is the bonus holding it there?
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
  learning_rate: !!float 2.5e-4
  gamma: 0.99
  ent_coef: 0.001

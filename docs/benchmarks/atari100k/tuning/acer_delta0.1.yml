# The atari entry of hyperparams/acer_atari100k.yml (n_steps 5, batch 16, replay ratio 8) with a trust region ten
# times tighter: trust_region_delta 0.1 instead of 1, every other setting as the entry has it. With the first entry
# (n_steps 20, a quarter of the updates) delta = 0.1 bound on about 39% of Breakout's states and scored 17.1 against
# 18.7 there, and 485.6 against 271.7 on Qbert (3 seeds each, docs/benchmarks/trust_region.md). The entry takes four
# times as many updates and its policy moves further from the average policy (on Boxing far and early): does a
# tighter trust region, the paper's stabiliser for many updates per env step, help it?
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
  learning_rate: !!float 2.5e-4
  gamma: 0.99
  ent_coef: 0.01

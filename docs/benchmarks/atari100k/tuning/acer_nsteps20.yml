# The first atari entry of hyperparams/acer_atari100k.yml (n_steps 20, until n_steps 5 replaced it): the settings of
# the runs recorded in docs/benchmarks/atari100k.md as "ACER, n_steps 20" and of the trust-region ablation in
# docs/benchmarks/trust_region.md. Updates per env step: (1 + 8) / (4 * 20) = 0.11, each on 16 segments of 20 steps.
# Measured, 30 full games per run, mean over seeds 0-2: Breakout 18.7, Boxing -3.3, Pong -19.4, MsPacman 349.8, Qbert
# 271.7; mean human-normalised score of the five 0.073.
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
  # the trust region on the probability vector (the paper's parametrisation): on the logits with delta = 1 it never
  # bound on Breakout in 12k steps; on the probabilities it binds on 4-8% of the states
  # (docs/benchmarks/trust_region.md) and on Breakout at 100k steps ACER scores 18.7 with it and 15.4 without, over 3
  # seeds; on Qbert 271.7 with it and 359.2 without (3 seeds; the last 10 training games 493 with it and 388 without);
  # with delta = 0.1 it binds on 39% of the states on Breakout and scores 17.1 (3 seeds; 18.7 with delta = 1), and on
  # Qbert 485.6 against 271.7 (3 seeds, ahead on each); over the two games delta = 1 has the higher mean
  # human-normalised score (0.299 against 0.279), so it stays
  trust_region_space: probabilities
  learning_rate: !!float 2.5e-4
  gamma: 0.99
  ent_coef: 0.01

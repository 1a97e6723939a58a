# ACER for Atari 100k (100k agent steps, 400k frames), in RL Baselines3 Zoo format: many more updates per env step
# than the 10M-step `atari` entry of acer.yml (4 envs instead of 16, replay ratio 8, a buffer that holds the whole
# run). Used by `scripts/benchmark.py --protocol atari100k`, or:
#
#   python scripts/train.py --env PongNoFrameskip-v4 --conf-file hyperparams/acer_atari100k.yml \
#       --env-kwargs max_num_frames_per_episode:108000
#
# Updates per env step: (1 + 8) / (4 * 20) = 0.11, each on 16 segments of 20 steps; replay memory: 100k steps of 7.1 KB,
# 0.7 GB. Untuned: the settings tried against it and their scores are in docs/benchmarks/atari100k.md ("Tuning: what
# was tried"); of them n_steps 5 (docs/benchmarks/atari100k/tuning/acer_nsteps5.yml) is ahead on every seed run of Pong
# and Qbert and behind on every seed of Breakout, and the entry keeps n_steps 20. Measured on the five games of the
# protocol, 30 full games per run, mean over the seeds run: Breakout 18.7 (seeds 0-2: 20.6, 14.2, 21.2;
# human-normalised 0.590; PPO with the zoo's atari entry, 3 seeds: 3.4; DQN with hyperparams/dqn_atari100k.yml,
# seed 0: 25.6), Boxing -3.3 (seeds 0-2: 0.7, -8.6, -1.9; -0.280; PPO -33.4), Pong -19.4 (seeds 0-2: -20.7, -16.4,
# -21.0; 0.038; PPO -21.0; DQN, seed 0: -10.8), MsPacman 349.8 (seeds 0-2: 396.0, 295.3, 358.0; 0.006; PPO 196.7), Qbert
# 271.7 (seeds 0-2: 216.7, 323.3, 275.0; 0.008; PPO 175.0); mean of the five 0.073. With actions sampled from the
# policy, seeds 1-2 score a mean of 0.168 (PPO, seeds 1-2: 0.016).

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

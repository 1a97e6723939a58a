# The atari entry of hyperparams/acer_atari100k.yml (n_steps 5, batch 16, replay ratio 8) with a features extractor
# (NatureCNN) of its own for the critic (policy_kwargs share_features_extractor=False), every other setting as the
# entry has it. On Boxing the entry's policy can collapse onto one action within one train() call while the policy
# gradient is near zero and the critic's gradient is hundreds of times its usual size: the critic moves the shared
# features, and the trust region, which acts on the policy gradient, cannot stop it. With its own extractor the
# critic's gradient no longer reaches the policy.
atari:
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnPolicy'
  policy_kwargs: "dict(share_features_extractor=False)"
  n_envs: 4
  n_timesteps: !!float 1e5
  n_steps: 5
  buffer_size: 100000
  batch_size: 16
  # replay ratio 4 on Breakout, seed 0: 13.8 greedy against 17.3, a slower start and a broader policy
  # (docs/benchmarks/atari100k/tuning/acer_rr4.yml)
  replay_ratio: 8
  replay_start: 1600
  # the trust region on the probability vector (the paper's parametrisation), measured with n_steps 20: on the logits
  # with delta = 1 it never bound on Breakout in 12k steps; on the probabilities it binds on 4-8% of the states
  # (docs/benchmarks/trust_region.md) and on Breakout at 100k steps ACER scores 18.7 with it and 15.4 without, over 3
  # seeds; on Qbert 271.7 with it and 359.2 without (3 seeds; the last 10 training games 493 with it and 388 without);
  # with delta = 0.1 it binds on 39% of the states on Breakout and scores 17.1 (3 seeds; 18.7 with delta = 1), and on
  # Qbert 485.6 against 271.7 (3 seeds, ahead on each); over the two games delta = 1 has the higher mean
  # human-normalised score (0.299 against 0.279), so it stays; with n_steps 5 it binds on 6-19% of the states, and
  # delta = 0.1 on this entry scored 17.9 on Breakout (3 seeds, ahead on each) and 1.1 on Boxing (seeds 0-1) against
  # 14.0 and 5.1 on the same seeds, binding on 29% and 23% of the states: over the two games delta = 1 again has the
  # higher mean (0.422 against 0.325; docs/benchmarks/atari100k/tuning/acer_delta0.1.yml)
  trust_region_space: probabilities
  learning_rate: !!float 2.5e-4
  gamma: 0.99
  ent_coef: 0.01
  # random_shift (DrQ's augmentation of replayed frames) stays 0: with 4 pixels, seed 0 scores 14.2 on Breakout and
  # 495.0 on Qbert against 17.3 and 460.0, its policy broader on both (docs/benchmarks/atari100k/tuning/acer_shift4.yml)

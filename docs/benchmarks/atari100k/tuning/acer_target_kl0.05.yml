# The atari entry of hyperparams/acer_atari100k.yml (n_steps 5, batch 16, replay ratio 8) with target_kl 0.05: a
# train() call skips its remaining replayed updates once KL[mu || pi] on the segment just collected (mu: the policy the
# call started with) exceeds 1.5 * 0.05, every other setting as the entry has it. On Boxing the entry's policy can
# leave its average within one call (KL to the average from 0.4 to 94 in its nine updates), each state's step inside
# the trust region all the while: the trust region bounds each state's own step, not how far the call's updates
# together move the policy. Does a limit on that stop the jumps?
# Boxing seed 1 (docs/benchmarks/trust_region.md): -3.3 greedy, 1.2 sampled (the entry's seed 1: 9.5, 4.6). The limit
# removed the runaway inside a call (largest KL to the average 11 against 140 in the first 21k steps, critic loss 19
# against 2,396) but not the jumps, which now build up over calls of one or two updates.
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
  target_kl: 0.05
  learning_rate: !!float 2.5e-4
  gamma: 0.99
  ent_coef: 0.01

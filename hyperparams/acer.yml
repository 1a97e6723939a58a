# ACER hyperparameters in RL Baselines3 Zoo format (read by scripts/train.py and scripts/benchmark.py).
#
# The comment above each entry says how it was chosen: entries marked as tuned were picked by a
# measured comparison, and their comment gives the score, the seeds and the budget; the others
# are untuned starting points, with whatever was measured for them. Scores against SB3 peers and
# how the entries were chosen: docs/benchmarks/README.md; every argument: docs/modules/acer.md.
#
# Keys not given take the ACER defaults: learning_rate 7e-4, n_steps 20, buffer_size 20000
# (transitions over all envs), batch_size 16 (segments of n_steps steps), replay_ratio 4,
# replay_start 1000 (env steps), gamma 0.99, ent_coef 0.01, q_coef 0.5, max_grad_norm 10,
# truncation_clip (c) 10, trust_region True, trust_region_delta 1, average_decay (alpha) 0.99,
# n_sdn_samples 5.
#
# Updates per env step = (1 + replay_ratio) / (n_envs * n_steps): in quick trials on CartPole and
# Pendulum this ratio, and a replay buffer much smaller than the run, decided most of the result.

# ---------------------------------------------------------------- discrete actions

# Tuned (3 seeds, 60k-100k steps, sweep of learning_rate / replay_ratio / buffer_size / batch_size / ent_coef):
# mean training return (last 10 episodes) >= 475 at 17.5k / 23.0k / 32.1k steps, final evaluation 500 / 500 / 500
# at 100k steps. See docs/benchmarks/README.md for the run against PPO and A2C (same command).
CartPole-v1:
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  n_steps: 5
  buffer_size: 10000
  replay_ratio: 8
  replay_start: 500

# untuned starting point
Acrobot-v1:
  n_envs: 8
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 20000
  replay_ratio: 4
  replay_start: 1000

# untuned starting point
LunarLander-v3:
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 50000
  replay_ratio: 4
  replay_start: 1000
  gamma: 0.99
  ent_coef: 0.01
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# untuned starting point (sparse reward: exploration is the problem, observations normalised)
MountainCar-v0:
  normalize: true
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 50000
  replay_ratio: 4
  replay_start: 1000
  ent_coef: 0.01

# untuned starting point
# The paper's Atari settings (k = 20 steps, replay ratio 4, c = 10, delta = 1, alpha = 0.99,
# entropy 0.01, RMSProp, linearly decayed learning rate 7e-4, 16 actors) with the replay scaled
# to memory: the paper keeps 50000 frames per actor (800k in all). With VecFrameStack the replay
# stores each 84x84 frame once (FrameStackTrajectoryReplayBuffer): about 7.1 KB per transition
# (frame 7056 B + mu 24 B + action, reward, flags), so 1M transitions take about 7.1 GB and
# 1.5M (about 10.7 GB) is what a 16 GB machine can afford with room left for torch and 16 envs.
atari:
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnPolicy'
  n_envs: 16
  n_timesteps: !!float 1e7
  n_steps: 20
  buffer_size: 1000000
  batch_size: 16
  replay_ratio: 4
  replay_start: 20000
  learning_rate: lin_7e-4
  gamma: 0.99
  ent_coef: 0.01
  q_coef: 0.5
  max_grad_norm: 10.0
  truncation_clip: 10.0
  trust_region: true
  trust_region_delta: 1.0
  average_decay: 0.99
  policy_kwargs: "dict(optimizer_class=RMSpropTFLike, optimizer_kwargs=dict(alpha=0.99, eps=1e-5))"

# ---------------------------------------------------------------- continuous actions (Box)

# Tuned (lightly: quick trials found 2 envs, n_steps 5, replay 8, batch 16, gamma 0.95 far better than the
# paper-style defaults, which stayed near -1100; only a fixed std of 0.3 was also
# tried, 1 seed, eval -89): 50k steps, 3 seeds, scripts/benchmark.py: final evaluation -137.3 +- 33.1
# (PPO -150.9 +- 32.2, A2C -1101.2 +- 87.1, zoo-tuned, same command); mean of the last 10 training
# returns >= -250 at 12.8k steps (median; PPO 40.8k). learn_std True, log_std_init 0, net [64, 64].
Pendulum-v1:
  n_envs: 2
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 20000
  batch_size: 16
  replay_ratio: 8
  gamma: 0.95

# untuned starting point
LunarLanderContinuous-v3:
  n_envs: 2
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 50000
  batch_size: 16
  replay_ratio: 8
  replay_start: 1000
  gamma: 0.99
  ent_coef: 0.001
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-0.5)"

# Tuned lightly (the trust region on and off, the learning rate's schedule, then the advantage head, 3 seeds each; the
# other MuJoCo entries share the settings under `<<:`, set their own policy_kwargs and keep the trust region).
# scripts/benchmark.py protocol, 300k steps, fixed std 0.3 (learn_std=False, log_std_init=-1.2), no trust region, the
# learning rate decayed linearly from 3e-4 to 0 (n_timesteps is 3e5 because the schedule runs over the whole budget),
# two hidden layers in the advantage head: final eval 7402 (seed 0), 6351 (seed 1) and 5997 (seed 2), 6583 +- 597.
# With advantage_net_arch=[256]: 6177, 5578 and 5277, 5677 +- 374; with that head and the constant 3e-4: 6297, 3309
# and 3760, 4455 +- 1315; with the constant rate and the trust region: 4442, 3066 and 3397, 3635 +- 586 (it bound on
# 22-24% of the states); with the learned std from -0.5, the trust region and the constant rate: 2859 +- 1730. PPO
# with the zoo HalfCheetah-v4 settings 4264 +- 277 (3 seeds), SAC 8054 and 8221 (seeds 0-1). A 20-trial Optuna study
# at 60k steps (learning rate, std, c, delta, average decay, q_coef, activation; docs/benchmarks/README.md) found no
# better constant setting; its runner-up (lr 2.3e-5, fixed std 1.35) scored 1929 at 300k. With one hidden layer in the
# head: normalize: true (and the constant rate) scored 2870 on seed 0; the decay started from 6e-4 (lin_6e-4) 1916
# and 4965 on seeds 0 and 1; batch_size 32 4746 (seed 0); replay_ratio 16 5666 (seed 0); n_correction_samples 5
# stalled near 1200 (seed 0, stopped at 145k steps); buffer_size 50000 1455 and 4896 (seeds 0 and 1). The second
# layer costs 1.33x the CPU time per replayed update.
HalfCheetah-v5:
  <<: &mujoco-defaults
    n_envs: 2
    n_timesteps: !!float 3e5  # the linear schedule below runs over the whole budget
    policy: 'MlpPolicy'
    n_steps: 5
    buffer_size: 100000
    batch_size: 16
    replay_ratio: 8
    replay_start: 10000
    gamma: 0.99
    ent_coef: 0.001
    learning_rate: lin_3e-4
    truncation_clip: 5.0
  trust_region: false
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256, 256], log_std_init=-1.2, learn_std=False)"

# Tuned lightly (the learning rate's schedule, 3 seeds each; a fixed std also tried, 1 seed), from a starting point
# picked at 50k steps (1 seed: final eval 1212 with normalize: true and log_std_init=-1.0, 507 with the shared
# defaults). scripts/benchmark.py protocol, 300k steps, the learning rate decayed linearly from 3e-4 to 0 (n_timesteps
# is 3e5 because the schedule runs over the whole budget): final eval 3174 (seed 0), 3445 (seed 1) and 1985 (seed 2),
# 2868 +- 634. With the constant 3e-4: 2581, 1765 and 1613, 1986 +- 425. PPO with the zoo Hopper-v4 settings 1015,
# 1004 and 538 (852 +- 222), SAC 3231 (seed 0). A fixed std of 0.3 (learn_std=False, log_std_init=-1.2) instead of the
# learned std scored 294 (seed 0, constant rate).
Hopper-v5:
  <<: *mujoco-defaults
  normalize: true
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.0)"

# Tuned lightly (the learning rate's schedule, 3 seeds each): the Hopper-v5 settings (normalised observations and
# rewards, log_std_init=-1.0, the learning rate decayed linearly from 3e-4 to 0; n_timesteps is 3e5 because the
# schedule runs over the whole budget). scripts/benchmark.py protocol, 300k steps: final eval 3982 (seed 0), 2321
# (seed 1) and 4333 (seed 2), 3545 +- 877. With the constant 3e-4: 1738, 2743 and 3292, 2591 +- 644. PPO with the zoo
# Walker2d-v4 settings, 3 seeds: 1120 +- 342; SAC with the zoo settings 4045 (seed 0). With HalfCheetah-v5's
# advantage_net_arch=[256, 256]: 891 (seed 0).
Walker2d-v5:
  <<: *mujoco-defaults
  normalize: true
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.0)"

# Tuned lightly (five settings compared at 300k steps): the Hopper-v5 settings (normalised observations and rewards,
# log_std_init=-1.0) and a constant learning rate of 1e-4, a third of the 3e-4 it was compared with.
# scripts/benchmark.py protocol, 300k steps: final eval 1766 (seed 0), 1162 (seed 1) and 893 (seed 2), 1274 +- 365,
# training returns still rising at the end; PPO with the zoo Ant-v4 settings 195 +- 28 (3 seeds). With lr 3e-4 the
# training return peaked at 967 (58k steps) and collapsed below 150; a fixed std of 0.3 ended at 377, ent_coef 0 at 196;
# without the trust region (trust_region: false) 1315 (seed 0, 1766 with it).
Ant-v5:
  <<: *mujoco-defaults
  n_timesteps: !!float 1e6
  normalize: true
  learning_rate: !!float 1e-4
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-1.0)"

# untuned starting point
Humanoid-v5:
  <<: *mujoco-defaults
  n_timesteps: !!float 2e6
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-0.5)"

# untuned starting point; measured once (1 seed, 30k steps, not 5e5): success rate 0.82 over 50
# deterministic evaluation episodes (info['success'] at the last step; random policy 0.08)
# gymnasium-robotics maze, Dict observations (observation, achieved_goal, desired_goal).
# scripts/train.py imports gymnasium_robotics when this env is asked for (as --gym-packages
# gymnasium_robotics would). The reward is sparse (1 at the goal) and, with the default
# continuing_task=True, the episode goes on after reaching it; "success" is logged by Monitor.
PointMaze_UMaze-v3:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: 'MultiInputPolicy'
  n_steps: 5
  buffer_size: 50000
  batch_size: 16
  replay_ratio: 8
  replay_start: 1000
  gamma: 0.99
  ent_coef: 0.001
  monitor_kwargs: "dict(info_keywords=('success',))"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=-0.5)"

# ---------------------------------------------------------------- recurrent (LSTM) policies
# Velocity-masked classic control (rl-zoo3 registers these envs: position and angle only, so a memory is needed).
# Observations and rewards are normalised (VecNormalize): without it the LSTM critic did not learn on
# CartPoleNoVel-v1 (explained variance about 0 and a random-level return after 20k steps, 1 seed).

# Tuned (lightly: a decayed against a constant learning rate, one setting at a time over 8 variants at 60k steps, then
# 9 more at 100k, 2 seeds each): 100k steps, 3 seeds, scripts/benchmark.py: final evaluation 500 / 500 / 500
# (RecurrentPPO with the zoo's ppo_lstm entry: 414.6 +- 120.7); mean training return >= 475 at 25.8k steps (median;
# 18.7k / 25.8k / 41.5k; RecurrentPPO 21.9k; n_steps 5: 39.4k). See docs/benchmarks/recurrent.md.
CartPoleNoVel-v1:
  normalize: true
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: 'MlpLstmPolicy'
  learning_rate: lin_1e-3
  n_steps: 10
  buffer_size: 10000
  replay_ratio: 8
  replay_start: 500
  policy_kwargs: "dict(lstm_hidden_size=64, net_arch=[64])"

# Tuned (lightly: a linearly decayed learning rate against a constant 7e-4, which ended at -1045 and -565 on two
# seeds; then n_steps 10 against 5): 100k steps, 3 seeds, scripts/benchmark.py: final evaluation -172.8 +- 19.7
# (-167.4 / -199.2 / -151.7; n_steps 5: -213.3 +- 76.0); RecurrentPPO with the zoo's ppo_lstm entry, 3 seeds:
# -211.8 +- 41.0. See docs/benchmarks/recurrent.md.
PendulumNoVel-v1:
  normalize: true
  n_envs: 2
  n_timesteps: !!float 1e5
  policy: 'MlpLstmPolicy'
  learning_rate: lin_7e-4
  n_steps: 10
  buffer_size: 20000
  batch_size: 16
  replay_ratio: 8
  gamma: 0.95
  policy_kwargs: "dict(lstm_hidden_size=64, net_arch=[64])"

# Recurrent ACER on Atari (CnnLstmPolicy), in RL Baselines3 Zoo format, beside the feedforward `atari` entry of
# acer.yml. Use it with the zoo's --conf-file:
#
#   python scripts/train.py --algo acer --env PongNoFrameskip-v4 --conf-file hyperparams/acer_lstm.yml
#
# The LSTM (256 units, as Stable-Baselines 2's CnnLstmPolicy) sits on NatureCNN's features; the replay stores its
# state with every step: 2 x 256 float32 = 2,048 bytes per step on top of the frame-stack replay's 7,101.5, so
# 9,149.5 bytes per step and 4.6 GB for the 500k transitions below. Untuned starting point.

atari:
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnLstmPolicy'
  n_envs: 16
  n_timesteps: !!float 1e7
  n_steps: 20
  buffer_size: 500000
  batch_size: 16
  replay_ratio: 4
  replay_start: 20000
  lstm_burn_in: 10
  learning_rate: lin_7e-4
  policy_kwargs: "dict(lstm_hidden_size=256, optimizer_class=RMSpropTFLike, optimizer_kwargs=dict(alpha=0.99, eps=1e-5))"

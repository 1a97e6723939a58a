# Trial 3 of the HalfCheetah-v5 study (acer_halfcheetah.log), the runner-up at 60k steps (1354 against the entry's
# 1487): a low learning rate (2.3e-5) and a large fixed std (exp(0.303) = 1.35), run at the full 300k steps: 1929
# (seed 0; the entry 4442).
HalfCheetah-v5:
  n_envs: 2
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 5
  buffer_size: 100000
  batch_size: 16
  replay_ratio: 8
  replay_start: 10000
  gamma: 0.99
  ent_coef: !!float 1.2415065128756015e-06
  learning_rate: !!float 2.2651839469255296e-05
  truncation_clip: 1.0
  trust_region_delta: 0.40857394575579303
  average_decay: 0.986295351607151
  q_coef: 0.6558719473682894
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), advantage_net_arch=[256], log_std_init=0.3031182748011845, learn_std=False, activation_fn=nn.ReLU)"

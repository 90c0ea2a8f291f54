# rl_zoo3 hyper-parameters of agents/configs/sac-preview.json, written by agents.zoo.zoo_files;
# train with: python -m rl_zoo3.train --algo sac --env halfcar_gym/HalfCarMR-v0 --gym-packages halfcar_gym --conf-file agents/zoo/sac.yml --seed 0 --env-kwargs speed_range:[5.0,24.0] preview_distance:5.0 preview_points:10 control_period:0.02
halfcar_gym/HalfCarMR-v0:
  n_envs: 8
  n_timesteps: 400000
  policy: "MlpPolicy"
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0)"
  learning_rate: 0.0003
  batch_size: 256
  buffer_size: 400000
  learning_starts: 4000
  train_freq: 1
  gradient_steps: 2
  gamma: 0.98
  tau: 0.01
  ent_coef: "auto_0.05"
  policy_kwargs: "dict(net_arch=[64, 64])"

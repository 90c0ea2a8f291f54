# rl_zoo3 hyper-parameters of agents/configs/ppo-preview.json, written by agents.zoo.zoo_files;
# train with: python -m rl_zoo3.train --algo ppo --env halfcar_gym/HalfCarMR-v0 --gym-packages halfcar_gym --conf-file agents/zoo/ppo.yml --seed 0 --env-kwargs speed_range:[5.0,24.0] preview_distance:5.0 preview_points:10 control_period:0.02
halfcar_gym/HalfCarMR-v0:
  n_envs: 8
  n_timesteps: 400000
  policy: "MlpPolicy"
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0)"
  learning_rate: 0.0003
  n_steps: 256
  batch_size: 256
  n_epochs: 5
  gamma: 0.98
  gae_lambda: 0.95
  policy_kwargs: "dict(net_arch=[64, 64])"

# SB3's TD3 (the strongest discrete-time baseline a user would pick for MuJoCo; not in the paper)
# rl-zoo hyperparameters for this package's envs; the paper's settings (docs/zoo.md; paper Section 5).
# Rewards are rates and the discount is a rate: gamma is exp(-0.8 h) at the task's native h, converted to the chosen h;
# on the LQ envs it is exp(-beta h) with the env's own beta (docs/environments.md).

default:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 3e-4
  batch_size: 256
  buffer_size: 1000000
  learning_starts: 10000
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400])"
  gamma: 0.96079  # exp(-0.8 h) at h = 0.05
  noise_type: 'normal'
  noise_std: 0.1
  policy_delay: 2
  target_policy_noise: 0.2

sb3_ct/Pendulum-v1:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 3e-3
  batch_size: 256
  buffer_size: 1000000
  learning_starts: 1000
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[64, 64])"
  gamma: 0.96079  # exp(-0.8 h) at the native h = 0.05; sb3-ct-train and the sweep convert it to another h
  noise_type: 'normal'
  noise_std: 0.1
  policy_delay: 2
  target_policy_noise: 0.2

sb3_ct/HalfCheetah-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 3e-4
  batch_size: 256
  buffer_size: 1000000
  learning_starts: 10000
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400])"
  gamma: 0.96079  # exp(-0.8 h) at the native h = 0.05; sb3-ct-train and the sweep convert it to another h
  noise_type: 'normal'
  noise_std: 0.1
  policy_delay: 2
  target_policy_noise: 0.2

sb3_ct/Hopper-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 3e-4
  batch_size: 256
  buffer_size: 1000000
  learning_starts: 10000
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400])"
  gamma: 0.99362  # exp(-0.8 h) at the native h = 0.008; sb3-ct-train and the sweep convert it to another h
  noise_type: 'normal'
  noise_std: 0.1
  policy_delay: 2
  target_policy_noise: 0.2

sb3_ct/Walker2d-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 3e-4
  batch_size: 256
  buffer_size: 1000000
  learning_starts: 10000
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400])"
  gamma: 0.99362  # exp(-0.8 h) at the native h = 0.008; sb3-ct-train and the sweep convert it to another h
  noise_type: 'normal'
  noise_std: 0.1
  policy_delay: 2
  target_policy_noise: 0.2

sb3_ct/LQ-v0:
  n_timesteps: !!float 3e4
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 1e-3
  batch_size: 256
  learning_starts: 1000
  tau: 0.005
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[32, 32])"
  noise_type: 'normal'
  noise_std: 0.1

sb3_ct/ModelAgnosticLQ-v0:
  n_timesteps: !!float 3e4
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 1e-3
  batch_size: 256
  learning_starts: 1000
  tau: 0.005
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[32, 32])"
  noise_type: 'normal'
  noise_std: 0.1

sb3_ct/ModelAwareLQ-v0:
  n_timesteps: !!float 3e4
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 1e-3
  batch_size: 256
  learning_starts: 1000
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[32, 32])"
  noise_type: 'normal'
  noise_std: 0.1

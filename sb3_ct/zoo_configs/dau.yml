# DAU (CT-DDPG with L = 1)
# rl-zoo hyperparameters for this package's envs; the paper's settings (docs/dau.md; paper Section 5).
# Rewards are rates and the discount is a rate (discount_rate: beta per second, per-step exp(-beta h)); the LQ
# entries take the env's own beta (docs/environments.md).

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
  discount_rate: 0.8
  terminal_weight: 0.002
  noise_type: 'normal'
  noise_std: 0.1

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
  discount_rate: 0.8
  terminal_weight: 0.002
  noise_type: 'normal'
  noise_std: 0.1

sb3_ct/HalfCheetah-v5:
  n_seconds: 50000  # seconds of experience over the 8 envs: 1M steps at HalfCheetah's h = 0.05
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 3e-4  # Adam rate of every network, the paper's
  batch_size: 256
  buffer_time: 20000  # replay capacity in seconds of experience
  learning_starts: 10000  # env steps
  tau: 0.005
  train_time: 0.05  # an update per 0.05 s of experience per env: the paper's m = 1 at h = 0.05, m = 5 at 0.01
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400])"
  discount_rate: 0.8
  terminal_weight: 0.002
  noise_type: 'white'
  noise_std: 0.022  # intensity per square root of a second: std 0.1 at h = 0.05, 0.22 at 0.01

sb3_ct/Hopper-v5:
  n_seconds: 50000  # seconds of experience over the 8 envs: 6.25M steps at the native h = 0.008
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 3e-4  # Adam rate of every network, the paper's
  batch_size: 256
  buffer_time: 20000  # replay capacity in seconds of experience
  learning_starts: 10000  # env steps
  tau: 0.005
  train_time: 0.05  # an update per 0.05 s of experience per env: every 6 steps at the native h = 0.008
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400])"
  discount_rate: 0.8
  terminal_weight: 0.002
  noise_type: 'white'
  noise_std: 0.022  # intensity per square root of a second: std 0.25 at the native h = 0.008

sb3_ct/Walker2d-v5:
  n_seconds: 50000  # seconds of experience over the 8 envs: 6.25M steps at the native h = 0.008
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 3e-4  # Adam rate of every network, the paper's
  batch_size: 256
  buffer_time: 20000  # replay capacity in seconds of experience
  learning_starts: 10000  # env steps
  tau: 0.005
  train_time: 0.05  # an update per 0.05 s of experience per env: every 6 steps at the native h = 0.008
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400])"
  discount_rate: 0.8
  terminal_weight: 0.002
  noise_type: 'white'
  noise_std: 0.022  # intensity per square root of a second: std 0.25 at the native h = 0.008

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
  policy_kwargs: "dict(net_arch=[32, 32], activation_fn=nn.SiLU)"  # smooth: ReLU's kinks kept the actor off the argmax
  terminal_weight: 1.0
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
  policy_kwargs: "dict(net_arch=[32, 32], activation_fn=nn.SiLU)"  # smooth: ReLU's kinks kept the actor off the argmax
  terminal_weight: 1.0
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
  terminal_weight: 1.0
  noise_type: 'normal'
  noise_std: 0.1

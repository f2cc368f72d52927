# CT-DDPG
# rl-zoo hyperparameters for this package's envs; the paper's settings (docs/ctddpg.md; paper Section 5).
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
  window_length: [2, 10]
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
  window_time: [0.02, 0.1]  # window duration in seconds (L = round(delta / h)): the paper's 2-10 steps at h = 0.01
  later_step_samples: 2  # 2 drawn later steps per window: a cheaper step, the same learning (docs/ctddpg.md)
  noise_type: 'normal'
  noise_std: 0.1

sb3_ct/HalfCheetah-v5:
  n_seconds: 50000  # seconds of experience over the 8 envs: 1M steps at HalfCheetah's h = 0.05
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 1e-3  # Adam rate of every network (the paper: 3e-4)
  batch_size: 256
  buffer_time: 20000  # replay capacity in seconds of experience
  learning_starts: 10000  # env steps
  tau: 0.005
  train_time: 0.05  # an update per 0.05 s of experience per env: the paper's m = 1 at h = 0.05, m = 5 at 0.01
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400])"
  discount_rate: 0.8
  terminal_weight: 0.002
  window_time: [0.02, 0.1]  # window duration in seconds, Pendulum's: L = 1-2 at h = 0.05, 2-10 at 0.01
  later_step_samples: 2
  noise_type: 'white'
  noise_std: 0.022  # intensity per square root of a second: std 0.1 at h = 0.05, 0.22 at 0.01

sb3_ct/Hopper-v5:
  n_seconds: 50000  # seconds of experience over the 8 envs: 6.25M steps at the native h = 0.008
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 1e-3  # Adam rate of every network (the paper: 3e-4)
  batch_size: 256
  buffer_time: 20000  # replay capacity in seconds of experience
  learning_starts: 10000  # env steps
  tau: 0.005
  train_time: 0.05  # an update per 0.05 s of experience per env: every 6 steps at the native h = 0.008
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400])"
  discount_rate: 0.8
  terminal_weight: 0.002
  window_time: [0.02, 0.1]  # window duration in seconds, Pendulum's: L = 2-12 at the native h = 0.008
  later_step_samples: 2
  noise_type: 'white'
  noise_std: 0.022  # intensity per square root of a second: std 0.25 at the native h = 0.008

sb3_ct/Walker2d-v5:
  n_seconds: 50000  # seconds of experience over the 8 envs: 6.25M steps at the native h = 0.008
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 1e-3  # Adam rate of every network (the paper: 3e-4)
  batch_size: 256
  buffer_time: 20000  # replay capacity in seconds of experience
  learning_starts: 10000  # env steps
  tau: 0.005
  train_time: 0.05  # an update per 0.05 s of experience per env: every 6 steps at the native h = 0.008
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400])"
  discount_rate: 0.8
  terminal_weight: 0.002
  window_time: [0.02, 0.1]  # window duration in seconds, Pendulum's: L = 2-12 at the native h = 0.008
  later_step_samples: 2
  noise_type: 'white'
  noise_std: 0.022  # intensity per square root of a second: std 0.25 at the native h = 0.008

sb3_ct/LQ-v0:
  # general 1-D LQ problems: the first-step advantage, white noise, a centred test function, an actor average
  n_seconds: 900  # seconds of experience over the 8 envs, at any h
  train_time: 0.01  # an update per 0.01 s of experience per env: the same gradient steps at every h
  buffer_size: 300000  # every transition at h = 1e-2, the last 300 s at h = 1e-3
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 1e-3
  batch_size: 1024
  learning_starts: 1000
  tau: 0.005
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[32, 32], activation_fn=nn.SiLU)"  # smooth: ReLU's kinks kept the actor off the argmax
  terminal_weight: 1.0
  window_length: [2, 10]
  advantage_gradient: 'first_step'
  noise_type: 'white'
  noise_std: 0.02  # white noise's intensity per square root of a second: std 0.2 at h = 1e-2, 0.63 at 1e-3
  centred_test_function: true
  actor_average_rate: !!float 3e-4  # predictions from the actor averaged over about 3k of the 45k gradient steps
  env_kwargs:
    time_features: 'fraction'  # time as 1 - t/T alone; merged with --env-kwargs, which win key by key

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
  window_length: [2, 10]
  noise_type: 'normal'
  noise_std: 0.1

sb3_ct/ModelAwareLQ-v0:
  n_timesteps: !!float 2e5  # 2,000 s of experience at the default h = 0.01 (125 episodes of each of 16 paths)
  policy: 'LinearQuadraticPolicy'
  policy_kwargs: "dict(target=1.0)"
  n_envs: 16
  # one-step windows, wide noise, 10 updates a step, a decaying rate; set for h = 0.01
  learning_rate: lin_3e-3
  batch_size: 256
  learning_starts: 1600
  train_freq: 1
  gradient_steps: 10
  window_length: 1
  advantage_gradient: 'window_start'
  terminal_weight: 1.0
  noise_type: 'normal'
  noise_std: 0.4

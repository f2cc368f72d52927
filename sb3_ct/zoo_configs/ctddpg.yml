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
  # windows of 0.02-0.1 s at every h (the paper's 2-10 steps at h = 0.01): with 2-10 steps CT-DDPG did not reach
  # -5.0 at h = 0.002 on any of 8 seeds, with 0.02-0.1 s it learned on 10 of 10 (docs/results.md)
  window_time: [0.02, 0.1]
  # the target evaluates 2 of a window's later steps (drawn, weighted to stay unbiased) in place of all of them:
  # the same learning on 30 of 30 runs at h = 0.05 / 0.01 / 0.002, a cheaper gradient step (docs/results.md)
  later_step_samples: 2
  noise_type: 'normal'
  noise_std: 0.1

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
  discount_rate: 0.8
  terminal_weight: 0.002
  window_length: [2, 10]
  noise_type: 'normal'
  noise_std: 0.1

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
  discount_rate: 0.8
  terminal_weight: 0.002
  window_length: [2, 10]
  noise_type: 'normal'
  noise_std: 0.1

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
  discount_rate: 0.8
  terminal_weight: 0.002
  window_length: [2, 10]
  noise_type: 'normal'
  noise_std: 0.1

sb3_ct/LQ-v0:
  # the budget in seconds of experience over the 8 envs (90k env steps at h = 1e-2, 900k at h = 1e-3), with an
  # update every 0.01 s of experience per env (every step at h = 1e-2, every 10th at h = 1e-3): the same
  # experience and gradient steps at every h. At h = 1e-3 the 90k steps before were a tenth of the experience:
  # general_2's gap to J* -0.023 / -0.468 / -0.173 -> -0.002 / -0.043 / -0.077, general_1's -0.010 / -0.002 / -0.009
  # -> -0.007 / -0.048 / -0.016 (seeds 0 / 1 / 2; longer runs drift, docs/results.md). At h = 1e-2, 3x the steps
  # of the model-agnostic entry: general_1 within 0.02 of J* on 3 of 3 seeds with 90k, 1 of 3 with 30k
  n_seconds: 900
  train_time: 0.01
  # a replay buffer of 300k transitions over the 8 envs in place of SB3's 1M: every transition of the run at
  # h = 1e-2 (its 90k), the last 300 s at h = 1e-3 (a third of the run). With the white noise below a transition
  # informs the advantage's action slope as much at every h, so per second h = 1e-2 has a tenth of the information
  # and keeping all of it helped there: general_2's gap to J* within 0.02 on 6 of 9 seeds, mean -0.013 (the last
  # 300 s: 5 of 9, -0.025); at h = 1e-3 keeping every transition missed on 1 of 4 seeds (-0.033), the last 300 s on
  # none of 5 (docs/experiment-log.md#actor-average)
  buffer_size: 300000
  policy: 'MlpPolicy'
  n_envs: 8
  learning_rate: !!float 1e-3
  # 4x the windows per gradient step, the same env steps: general_2's gap to J* -0.102 -> -0.062 (mean of 3 seeds),
  # general_1's unchanged (-0.024) (docs/results.md)
  batch_size: 1024
  learning_starts: 1000
  # a 4x faster target (0.02) ends general_1's late drift at h = 1e-3 (-0.048 -> -0.012 on seed 1) but leaves
  # general_2's seed 0 at -0.219 (-0.002 with 0.005), and is worse at h = 1e-2 (docs/results.md)
  tau: 0.005
  gradient_steps: 4
  # smooth networks: with ReLU the advantage rate is piecewise linear in the action and the actor cannot
  # settle on its argmax (a kink); SiLU cut the model-agnostic gap to J* from ~0.02 to ~0.001 (docs/results.md)
  policy_kwargs: "dict(net_arch=[32, 32], activation_fn=nn.SiLU)"
  terminal_weight: 1.0
  window_length: [2, 10]
  # the advantage fitted to the residual of its window's first step alone, the value to the whole window's, with
  # exploration by a white noise of 0.02 per sqrt(s) (i.i.d. draws of std 0.02 / sqrt(h): 0.2 at h = 1e-2, 0.63 at
  # 1e-3; one step's residual informs the advantage's action slope in proportion to h sigma^2, the same at every h
  # with it) and the test function centred on that noise (without it the curvature leaked 10-20x at h = 1e-3).
  # Gap to J* within 0.02: general_2 at h = 1e-3 on 5 of 5 seeds (mean -0.009; the entry before, a first step of
  # 0.01 s with i.i.d. noise of 0.1, 2 of 5, mean -0.043), at h = 1e-2 on 5 of 9 (mean -0.025; the entry before
  # 6 of 9, mean -0.018: a little worse there, where the centring costs); general_1 on 6 of 6 (seeds 0-2, both h;
  # -0.001 to -0.006). 16 of 20 runs within, the entry before 14 (docs/experiment-log.md#white-noise-0.02)
  advantage_gradient: 'first_step'
  action_noise: 'white'
  exploration_intensity: 0.02
  centred_test_function: true
  # deterministic predictions (evaluation, deployment) from a moving average of the actor's weights over about 3k of
  # the run's 45k gradient steps (rollouts and training keep the live actor): late in a run the actor wanders around
  # the critic's argmax (general_2 at h = 1e-2: -0.003 to -0.033 along training). With it and the buffer above every
  # run made is within 0.02 of J*: general_2 9 of 9 at h = 1e-2 (mean -0.006; the live actor 6 of 9, -0.013) and
  # 5 of 5 at h = 1e-3, general_1 3 of 3 and 3 of 3; the entry before 16 of the same 20 (docs/experiment-log.md#actor-average).
  # Over about 10k steps (1e-4) the average trailed the still-improving h = 1e-3 runs. It belongs to this budget:
  # with a run of a few thousand steps it still holds the initial actor (use a faster rate or none)
  actor_average_rate: !!float 3e-4
  # time observed as the remaining fraction 1 - t/T alone, not with the paper's sinusoid as well: general_2's gap to
  # J* -0.053 -> -0.022 (mean of 3 seeds, every seed closer), general_1's -0.012 -> -0.008 (docs/results.md);
  # merged with --env-kwargs (the problem's coefficients), which win key by key
  env_kwargs:
    time_features: 'fraction'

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
  # smooth networks: with ReLU the advantage rate is piecewise linear in the action and the actor cannot
  # settle on its argmax (a kink); SiLU cut the model-agnostic gap to J* from ~0.02 to ~0.001 (docs/results.md)
  policy_kwargs: "dict(net_arch=[32, 32], activation_fn=nn.SiLU)"
  terminal_weight: 1.0
  window_length: [2, 10]
  noise_type: 'normal'
  noise_std: 0.1

sb3_ct/ModelAwareLQ-v0:
  n_timesteps: !!float 2e5  # 2,000 s of experience at the default h = 0.01 (125 episodes of each of 16 paths)
  policy: 'LinearQuadraticPolicy'
  policy_kwargs: "dict(target=1.0)"
  n_envs: 16
  # one-step windows, wide i.i.d. noise (0.4 of the box, 2 in env units), 10 updates a step and a learning rate
  # decayed over the run: the learned gain (true 2.5) at this budget went from 0.82 / 2.02 / 1.63 (L = 10, "window",
  # noise 0.1, one update a step; seeds 0-2) to 2.28-3.07 on seeds 0-4, mean 2.52, the rate decayed to 1 % of
  # its start (lin_ decays it to 0), docs/experiment-log.md#model-aware-entry. The paper uses L = 100 (at h = 1e-3); here
  # longer windows did not settle (docs/experiment-log.md#one-step-windows). Measured at h = 0.01 only.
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

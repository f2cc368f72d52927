# Sizing of the robotic benchmark (the paper's Section 5.2 at CPU scale): one seed of SB3's TD3 and DDPG, and of CT-DDPG's
# entry (with DAU and the paper's actor to screen why it misses), at HalfCheetah's native h, one env, one update per env
# step, 256-unit networks: the budget at which they learn.
#   sb3-ct-sweep sweeps/mujoco_sizing.yml --n-jobs 2 && sb3-ct-plot results/mujoco_sizing/results.csv
name: mujoco_sizing
tasks: [sb3_ct/HalfCheetah-v5]
step_sizes: [native]
noise_levels: [0.0]
noise_scaling: brownian
algorithms: [td3, ddpg, ctddpg, dau, ctddpg_paper, ctddpg_all_later_steps, ctddpg_window_gradient]
seeds: [0]
budget: {seconds: 3000}            # 60k env steps (and updates) at h = 0.05
# CT-DDPG's and DAU's entries as they were when this ran (the paper's settings in steps), given here explicitly
hyperparams:
  td3: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])"}
  ddpg: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])"}
  ctddpg: &steps {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])", later_step_samples: 2,
                  window_time: null, window_length: [2, 10], train_time: null, train_freq: 1, buffer_time: null,
                  buffer_size: 1000000, noise_type: 'normal', noise_std: 0.1}
  # screening the cause of CT-DDPG's miss: one-step windows (DAU), and the paper's actor (no warm-up, no penalty)
  dau: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])", train_time: null, train_freq: 1,
        buffer_time: null, buffer_size: 1000000, noise_type: 'normal', noise_std: 0.1}
  ctddpg_paper: *steps
  # every later step of the window evaluated, and the paper's literal gradient through all of them
  ctddpg_all_later_steps: {<<: *steps, later_step_samples: null}
  ctddpg_window_gradient: {<<: *steps, later_step_samples: null}

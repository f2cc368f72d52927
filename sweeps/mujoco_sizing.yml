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
hyperparams:
  td3: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])"}
  ddpg: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])"}
  ctddpg: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])", later_step_samples: 2}
  # screening the cause of CT-DDPG's miss: one-step windows (DAU), and the paper's actor (no warm-up, no penalty)
  dau: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])"}
  ctddpg_paper: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])", later_step_samples: 2}
  # every later step of the window evaluated, and the paper's literal gradient through all of them
  ctddpg_all_later_steps: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])"}
  ctddpg_window_gradient: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])"}

# Probe of CT-DDPG's gap at HalfCheetah's native h: mujoco_learning_rate.yml's native cells (1e-3) with windows of
# 0.1-0.5 s (the paper's 2-10 steps at h = 0.05) in place of the entry's 0.02-0.1 s (docs/results.md).
#   sb3-ct-sweep sweeps/mujoco_windows.yml --n-jobs 2
name: mujoco_windows
tasks: [sb3_ct/HalfCheetah-v5]
settings: [[native, 0.0]]
noise_scaling: brownian
algorithms: [ctddpg]
seeds: [0, 1, 2]
budget: {seconds: 3000}
evaluation: {every_seconds: 150, episodes: 2}
step_size_hyperparams:
  native: {learning_starts: 10000}
hyperparams:
  ctddpg: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 1e-3, window_time: [0.1, 0.5]}

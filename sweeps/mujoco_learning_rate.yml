# mujoco_cpu.yml's cells at one Adam rate of 1e-3 for every network (SB3's default for DDPG and TD3) in place of
# the paper's 3e-4 (CT-DDPG's MuJoCo entries take 1e-3); the rest as there (docs/results.md#robotic-tasks-section-52).
#   sb3-ct-sweep sweeps/mujoco_learning_rate.yml --n-jobs 2
name: mujoco_learning_rate
tasks: [sb3_ct/HalfCheetah-v5]
settings: [[native, 0.0], [x0.2, 2.0]]
noise_scaling: brownian
algorithms: [ctddpg, ddpg, td3, sac, ddpg_nstep, dau]
seeds: [0, 1, 2, 3, 4]
budget: {seconds: 3000}
n_step_seconds: 0.3
evaluation: {every_seconds: 150, episodes: 2}
step_size_hyperparams:
  native: {learning_starts: 10000}
  x0.2: {learning_starts: 50000, train_freq: 5}
hyperparams:
  ctddpg: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 1e-3}
  ddpg: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 1e-3}
  dau: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 1e-3}
  ddpg_nstep: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 1e-3}
  td3: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 1e-3}
  sac: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 1e-3}

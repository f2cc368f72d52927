# The paper's robotic benchmark (Section 5.2) at CPU scale: (a) the native h without noise, (b) h / 5 with a
# Brownian force noise; every algorithm with one env, 256-unit networks, 3,000 s of experience per cell and the same
# updates per second at both h (SB3's algorithms: train_freq 5 at h / 5; CT-DDPG and DAU: their entries' train_time);
# every network at the paper's Adam rate 3e-4 (mujoco_learning_rate.yml: the same cells at 1e-3); deterministic
# evaluations on a separate env every 150 s (docs/results.md#robotic-tasks-section-52).
#   sb3-ct-sweep sweeps/mujoco_cpu.yml --n-jobs 2
#   sb3-ct-plot results/mujoco_cpu/results.csv --kind eval --value undiscounted_return --threshold 75 --smoothing 3 \
#     --also integral_return
name: mujoco_cpu
tasks: [sb3_ct/HalfCheetah-v5]
settings: [[native, 0.0], [x0.2, 2.0]]  # sigma 2 costs the native-h TD3 policy 21 % at h = 0.01 (docs/results.md)
noise_scaling: brownian
algorithms: [ctddpg, ddpg, td3, sac, ddpg_nstep, dau]
seeds: [0, 1, 2]
budget: {seconds: 3000}            # 60k updates at both h
n_step_seconds: 0.3                # n-step DDPG over the mean duration of CT-DDPG's windows: n = 6, then 30
evaluation: {every_seconds: 150, episodes: 2}
step_size_hyperparams:
  native: {learning_starts: 10000}
  x0.2: {learning_starts: 50000, train_freq: 5}   # 500 s before learning, an update per 0.05 s
hyperparams:
  ctddpg: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 3e-4}
  dau: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 3e-4}
  ddpg: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 3e-4}
  ddpg_nstep: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 3e-4}
  td3: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 3e-4}
  sac: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 3e-4}

# A small Pendulum sweep that fits about 20 minutes on 2 cores (docs/results.md)
name: pendulum_smoke
tasks: [sb3_ct/Pendulum-v1]
step_sizes: [native, x0.2]
noise_levels: [0.0, 2.0]
noise_scaling: per_step
algorithms: [ctddpg, dau, ctspg, ddpg, ddpg_nstep, sac]
seeds: [0]
budget: {env_steps: 80000}
n_step: 5
hyperparams:
  ctddpg: {learning_starts: 1000}
  dau: {learning_starts: 1000}
  ctspg: {learning_starts: 1000}
  ddpg: {learning_starts: 1000}
  ddpg_nstep: {learning_starts: 1000}
  sac: {learning_starts: 1000}

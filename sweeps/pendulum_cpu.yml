# Pendulum alone, with 3 seeds and 3.2x the physical time of cpu_small: about 45 minutes on 2 cores
#   sb3-ct-sweep sweeps/pendulum_cpu.yml --n-jobs 2 && sb3-ct-plot results/pendulum_cpu/results.csv
name: pendulum_cpu
tasks: [sb3_ct/Pendulum-v1]
step_sizes: [native, x0.2]        # h = 0.05 s and 0.01 s
noise_levels: [0.0, 2.0]
noise_scaling: per_step
algorithms: [ctddpg, dau, ctspg, ctspg_window, ddpg, ddpg_nstep, sac]
seeds: [0, 1, 2]
budget: {seconds: 400}             # 40 episodes of 10 s per env, 320 in all, at every h
n_step: 5
step_size_hyperparams:             # the paper's update frequency m = 5 for the smaller h
  x0.2: {train_freq: 5}
hyperparams:
  ctddpg: {learning_starts: 2000}
  dau: {learning_starts: 2000}
  ctspg: {learning_starts: 2000}
  ctspg_window: {learning_starts: 2000}
  ddpg: {learning_starts: 2000}
  ddpg_nstep: {learning_starts: 2000}
  sac: {learning_starts: 2000}

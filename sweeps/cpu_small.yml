# CPU-scale preset of the paper's robotic comparison (Section 5.2): about 1.5 hours on 2 cores
#   sb3-ct-sweep sweeps/cpu_small.yml --n-jobs 2 && sb3-ct-plot results/cpu_small/results.csv
name: cpu_small
tasks: [sb3_ct/Pendulum-v1, sb3_ct/HalfCheetah-v5]
step_sizes: [native, x0.2]        # h = 0.05 s and 0.01 s for both tasks
noise_levels: [0.0, 2.0]
noise_scaling: per_step            # the paper's literal scaling
algorithms: [ctddpg, dau, ctspg, ddpg, ddpg_nstep, sac]
seeds: [0, 1, 2]
budget: {seconds: 125}             # physical seconds per env, at every h (20k env steps at the native h)
n_step: 5
step_size_hyperparams:             # the paper's update frequency m = 5 for the smaller h
  x0.2: {train_freq: 5}
hyperparams:
  ctddpg: {learning_starts: 2000}
  dau: {learning_starts: 2000}
  ctspg: {learning_starts: 2000}
  ddpg: {learning_starts: 2000}
  ddpg_nstep: {learning_starts: 2000}
  sac: {learning_starts: 2000}

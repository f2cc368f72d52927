# Does CT-DDPG learn on every seed? Pendulum at h = 0.05, 0.01 and 0.002, without noise and with a
# brownian force noise, 5 seeds, CT-DDPG's variants against the baselines, 400 physical seconds per env.
#   sb3-ct-sweep sweeps/robustness.yml --n-jobs 2 [--only algorithm=ctddpg,ddpg_nstep]
#   sb3-ct-plot results/robustness/results.csv --threshold -5.0     # robustness.md: success rate, time to -5
# The whole grid (270 cells) is several hours on 2 cores; docs/results.md says which cells were run.
name: robustness
tasks: [sb3_ct/Pendulum-v1]
step_sizes: [native, x0.2, x0.04]   # h = 0.05, 0.01, 0.002 s
noise_levels: [0.0, 1.0]
noise_scaling: brownian             # angular acceleration noise sigma xi / sqrt(h): the same SDE at every h
algorithms: [ctddpg, ctddpg_paper, ctddpg_no_penalty, ctddpg_no_warmup, ctddpg_step_window, dau, ddpg, ddpg_nstep, sac]
seeds: [0, 1, 2, 3, 4]
budget: {seconds: 400}              # 40 episodes of 10 s per env, 320 in all, at every h
n_step: 5
step_size_hyperparams:              # at every h: one gradient step per 0.05 s of experience per env,
  native: {learning_starts: 2000}   # and 12.5 s per env of random actions before learning starts
  x0.2: {train_freq: 5, learning_starts: 10000}
  x0.04: {train_freq: 25, learning_starts: 50000}

# CT-SPG with L = 1 (ctspg) and with L ~ U[2, 10] through the paper's full gradient (ctspg_window_full); Pendulum
# at h = 0.05 and 0.01, the robustness settings.
#   sb3-ct-sweep sweeps/ctspg_penalty.yml --n-jobs 2
#   sb3-ct-plot results/ctspg_penalty/results.csv --threshold -5.0
name: ctspg_penalty
tasks: [sb3_ct/Pendulum-v1]
step_sizes: [native, x0.2]          # h = 0.05, 0.01 s
noise_levels: [0.0]
algorithms: [ctspg, ctspg_window_full]
seeds: [0, 1, 2]
budget: {seconds: 400}
step_size_hyperparams:
  native: {learning_starts: 2000}
  x0.2: {train_freq: 5, learning_starts: 10000}

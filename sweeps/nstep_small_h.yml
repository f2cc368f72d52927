# n-step DDPG at h = 0.002 with n = 25 steps (0.05 s, the physical horizon of n = 5 at h = 0.01), the
# settings of sweeps/robustness.yml at that h: is CT-DDPG's lead there only the longer window in seconds?
#   sb3-ct-sweep sweeps/nstep_small_h.yml --n-jobs 2      (docs/results.md, Robustness of CT-DDPG)
name: nstep_small_h
tasks: [sb3_ct/Pendulum-v1]
step_sizes: [x0.04]                 # h = 0.002 s
noise_levels: [0.0]
noise_scaling: brownian
algorithms: [ddpg_nstep]
seeds: [0, 1, 2]
budget: {seconds: 400}
n_step: 25
step_size_hyperparams:
  x0.04: {train_freq: 25, learning_starts: 50000}

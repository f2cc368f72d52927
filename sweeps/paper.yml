# The paper's robotic comparison at full scale (Section 5.2), for a bigger machine:
#   sb3-ct-sweep sweeps/paper.yml --n-jobs 32
# or several machines sharing one sweep:
#   sb3-ct-sweep sweeps/paper.yml --storage postgresql://user:password@host/sweeps
name: paper
tasks: [sb3_ct/Pendulum-v1, sb3_ct/HalfCheetah-v5, sb3_ct/Hopper-v5, sb3_ct/Walker2d-v5]
step_sizes: [native, x0.2, x0.04]
noise_levels: [0.0, 1.0, 5.0]
noise_scaling: per_step
algorithms: [ctddpg, dau, ctspg, ctspg_window, ddpg, ddpg_nstep, sac]
seeds: [0, 1, 2, 3, 4]
budget: {seconds: 2500}            # physical seconds per env: the same simulated time at every h
n_step: 5
step_size_hyperparams:             # the paper's update frequency m = 5 for the smaller h
  x0.2: {train_freq: 5}
  x0.04: {train_freq: 5}

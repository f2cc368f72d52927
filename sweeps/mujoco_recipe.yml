# Screening for the MuJoCo recipe: CT-DDPG with the advantage fitted to each window's first step alone
# (advantage_gradient: first_step), at HalfCheetah's native h, the settings of sweeps/mujoco_sizing.yml, 2 seeds.
#   sb3-ct-sweep sweeps/mujoco_recipe.yml --n-jobs 2
# Run with the entry of the sizing sweep (windows of 2-10 steps, Gaussian noise 0.1), given here explicitly.
name: mujoco_recipe
tasks: [sb3_ct/HalfCheetah-v5]
step_sizes: [native]
noise_levels: [0.0]
noise_scaling: brownian
algorithms: [ctddpg]
seeds: [0, 1]
budget: {seconds: 3000}            # 60k env steps (and updates) at h = 0.05
hyperparams:
  ctddpg: {n_envs: 1, learning_starts: 10000, policy_kwargs: "dict(net_arch=[256, 256])", later_step_samples: 2,
           advantage_gradient: first_step, window_time: null, window_length: [2, 10], train_time: null,
           train_freq: 1, buffer_time: null, buffer_size: 1000000, noise_type: 'normal', noise_std: 0.1}

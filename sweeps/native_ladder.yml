# CT-DDPG at HalfCheetah's native h, one change a rung toward DDPG (issue 59; docs/results.md#robotic-tasks-section-52):
# the settings of mujoco_learning_rate.yml's native cells, whose CT-DDPG and DDPG rows are the ladder's two ends.
#   sb3-ct-sweep sweeps/native_ladder.yml --n-jobs 2
name: native_ladder
tasks: [sb3_ct/HalfCheetah-v5]
settings: [[native, 0.0]]
noise_scaling: brownian
algorithms: [ctddpg_shared_trunk, ctddpg_obs_norm, ctddpg_layer_norm]
seeds: [0, 1, 2]
budget: {seconds: 3000}
evaluation: {every_seconds: 150, episodes: 2}
step_size_hyperparams:
  native: {learning_starts: 10000}
hyperparams:
  ctddpg_shared_trunk: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256], shared_critic_layers=1)", learning_rate: !!float 1e-3}
  ctddpg_obs_norm: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 1e-3}
  ctddpg_layer_norm: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256], critic_layer_norm=True)", learning_rate: !!float 1e-3}

# CT-DDPG at HalfCheetah's native h, one change a rung toward DDPG (docs/results.md#the-native-step-a-ladder-of-one-change-rungs):
# the settings of mujoco_learning_rate.yml's native cells, whose CT-DDPG and DDPG rows are the ladder's two ends; the
# rungs that change the critic's form are benchmarks/probes/critic_variants.py's, run on those cells.
#   sb3-ct-sweep sweeps/native_ladder.yml --n-jobs 2
name: native_ladder
tasks: [sb3_ct/HalfCheetah-v5]
settings: [[native, 0.0]]
noise_scaling: brownian
algorithms: [ctddpg_obs_norm, ctddpg_layer_norm]
seeds: [0, 1, 2]
budget: {seconds: 3000}
evaluation: {every_seconds: 150, episodes: 2}
step_size_hyperparams:
  native: {learning_starts: 10000}
hyperparams:
  ctddpg_obs_norm: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256])", learning_rate: !!float 1e-3}
  ctddpg_layer_norm: {n_envs: 1, policy_kwargs: "dict(net_arch=[256, 256], critic_layer_norm=True)", learning_rate: !!float 1e-3}

"""rl_zoo3 integration: registration of the package's algorithms, Optuna samplers, train and enjoy commands."""

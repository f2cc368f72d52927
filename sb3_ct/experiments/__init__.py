"""
Experiment tooling on top of the library and its rl_zoo3 integration: sweeps over tasks, step sizes, noise
levels, algorithms and seeds (:mod:`~sb3_ct.experiments.sweep`), their plots and tables
(:mod:`~sb3_ct.experiments.plotting`) and the demo (:mod:`~sb3_ct.experiments.demo`).
"""

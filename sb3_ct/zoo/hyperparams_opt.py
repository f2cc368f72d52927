"""
Optuna samplers and converters of this package's algorithms, in rl_zoo3's conventions, and the trials' pruning
evaluation (:class:`TrialIntegralReturnEvalCallback`).

A sampler draws a trial's parameters and returns the algorithm's keyword arguments (action noise
included, as an object); a converter turns a finished trial's raw parameters back into
hyperparameters (``-optimize`` then ``--trial-id`` / best trial), leaving the action noise as
``noise_type`` / ``noise_std`` for rl_zoo3 to build, or ``action_noise=None``, so that neither key
ever reaches the algorithm.
"""

from __future__ import annotations

from typing import Any

import optuna
from stable_baselines3.common.vec_env import VecEnv

from sb3_ct.common.evaluation import IntegralReturnEvalCallback
from sb3_ct.common.noise import make_action_noise

NET_WIDTHS = (32, 64, 256, 400)
NOISE_TYPES = ("normal", "ornstein-uhlenbeck", None)


def has_fixed_form(additional_args: dict) -> bool:
    """Whether the entry's policy has fixed parametric forms (``LinearQuadraticPolicy``), hence no width to tune."""
    policy = additional_args.get("policy")
    return getattr(policy, "__name__", policy) == "LinearQuadraticPolicy"


def _sample_common(trial: optuna.Trial, window: bool, noise: bool, network: bool = True) -> None:
    trial.suggest_float("learning_rate", 1e-5, 1e-2, log=True)
    trial.suggest_int("batch_size_pow", 5, 9)  # 32 to 512
    if network:
        trial.suggest_categorical("net_width", list(NET_WIDTHS))
    trial.suggest_float("tau", 1e-3, 0.08, log=True)
    trial.suggest_int("train_freq", 1, 10)
    trial.suggest_float("terminal_weight", 1e-4, 1.0, log=True)
    if window:
        trial.suggest_int("window_low", 1, 10)
        trial.suggest_int("window_span", 0, 10)
    if noise:
        trial.suggest_categorical("noise_type", list(NOISE_TYPES))
        trial.suggest_float("noise_std", 0.0, 0.5)


def convert_ct_params(params: dict[str, Any]) -> dict[str, Any]:
    """Raw trial parameters -> hyperparameters of a continuous-time algorithm."""
    params = dict(params)
    hyperparams: dict[str, Any] = {}
    for key in ("learning_rate", "tau", "terminal_weight", "temperature"):
        if key in params:
            hyperparams[key] = params.pop(key)
    if "batch_size_pow" in params:
        hyperparams["batch_size"] = 2 ** params.pop("batch_size_pow")
    if "train_freq" in params:
        # one gradient step per collected step of each env, as rl_zoo3's converters do
        hyperparams["train_freq"] = hyperparams["gradient_steps"] = params.pop("train_freq")
        hyperparams["train_time"] = None  # the sampled frequency, in steps, replaces an entry's in seconds
    if "net_width" in params:
        width = params.pop("net_width")
        hyperparams["policy_kwargs"] = dict(net_arch=[width, width])
    if "window_low" in params:
        low = params.pop("window_low")
        hyperparams["window_length"] = (low, low + params.pop("window_span", 0))
        hyperparams["window_time"] = None  # the sampled window, in steps, replaces an entry's window in seconds
    if "noise_type" in params:
        noise_type, noise_std = params.pop("noise_type"), params.pop("noise_std", 0.0)
        if noise_type is None:
            hyperparams["action_noise"] = None
        else:
            hyperparams.update(noise_type=noise_type, noise_std=noise_std)
    hyperparams.update(params)  # anything else a custom sampler added
    return hyperparams


def with_action_noise(hyperparams: dict[str, Any], n_actions: int) -> dict[str, Any]:
    """
    Replace rl_zoo3's ``noise_type`` / ``noise_std`` by an ``action_noise`` object, for a tuning trial,
    whose sampled kwargs go to the model's constructor without rl_zoo3's noise handling.

    :param hyperparams: the kwargs; ``noise_type`` and ``noise_std`` (default 0) are removed from them
    :param n_actions: size of the action space
    """
    noise_type = hyperparams.pop("noise_type", None)
    noise_std = hyperparams.pop("noise_std", 0.0)
    if noise_type is not None:
        hyperparams["action_noise"] = make_action_noise(noise_type, noise_std, n_actions)
    return hyperparams


def sample_ctddpg_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for CT-DDPG: learning rate, batch size, width (not for ``LinearQuadraticPolicy``, whose forms are
    fixed), tau, train_freq, terminal weight, window, noise. ``additional_args["policy"]`` is the entry's policy.
    """
    _sample_common(trial, window=True, noise=True, network=not has_fixed_form(additional_args))
    return with_action_noise(convert_ct_params(trial.params), n_actions)


def sample_dau_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sampler for DAU: CT-DDPG's without the window (always one step)."""
    _sample_common(trial, window=False, noise=True, network=not has_fixed_form(additional_args))
    return with_action_noise(convert_ct_params(trial.params), n_actions)


def sample_ctspg_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sampler for CT-SPG: CT-DDPG's without exploration noise (the policy is stochastic), plus the temperature."""
    _sample_common(trial, window=True, noise=False)
    trial.suggest_float("temperature", 1e-3, 1.0, log=True)
    return convert_ct_params(trial.params)


HYPERPARAMS_SAMPLER = {"ctddpg": sample_ctddpg_params, "dau": sample_dau_params, "ctspg": sample_ctspg_params}
HYPERPARAMS_CONVERTER = {"ctddpg": convert_ct_params, "dau": convert_ct_params, "ctspg": convert_ct_params}


class TrialIntegralReturnEvalCallback(IntegralReturnEvalCallback):
    """
    rl_zoo3's ``TrialEvalCallback`` scored by the integral return: reports each evaluation's mean integral
    return to the Optuna trial and stops training when the pruner says so.

    :param eval_env: the evaluation env
    :param trial: the Optuna trial
    :param n_eval_episodes: episodes per evaluation
    :param eval_freq: evaluate every ``eval_freq`` calls (vector env steps)
    :param deterministic: use the deterministic action
    :param best_model_save_path: folder for the trial's ``best_model.zip``
    :param log_path: folder for the trial's ``evaluations.npz``
    :param verbose: Verbosity level
    """

    def __init__(
        self,
        eval_env: VecEnv,
        trial: optuna.Trial,
        n_eval_episodes: int = 5,
        eval_freq: int = 10000,
        deterministic: bool = True,
        best_model_save_path: str | None = None,
        log_path: str | None = None,
        verbose: int = 0,
    ):
        super().__init__(
            eval_env,
            n_eval_episodes=n_eval_episodes,
            eval_freq=eval_freq,
            deterministic=deterministic,
            best_model_save_path=best_model_save_path,
            log_path=log_path,
            verbose=verbose,
        )
        self.trial = trial
        self.eval_idx = 0
        self.is_pruned = False

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            super()._on_step()
            self.eval_idx += 1
            self.trial.report(self.last_mean_reward, self.eval_idx)
            if self.trial.should_prune():
                self.is_pruned = True
                return False
        return True

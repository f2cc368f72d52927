"""
rl_zoo3's ``ExperimentManager`` for continuous-time tasks: scores, trials and discounts that mean what they say.

:func:`register` plugs the package into rl_zoo3: ``ctddpg``, ``dau`` and ``ctspg`` into its ``ALGOS``, their
samplers and converters into ``HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER``, and
:class:`ContinuousTimeExperimentManager` in place of the ``ExperimentManager`` of its train module, which is what
``sb3-ct-train`` runs. Over rl_zoo3's it

- evaluates (``--eval-freq``, ``best_model.zip``) and tunes (the ``-optimize`` objective and its pruning) by
  the integral return (:mod:`sb3_ct.common.evaluation`), for the package's algorithms and for SB3's on the
  package's envs, so that baselines are scored the same way;
- retrains exactly the trial ``--trial-id N`` names (trial 0 included, its action noise included), says so,
  and names the best trial; bad trial ids and study names get clear errors;
- reads a budget in physical seconds (an entry's ``n_seconds``, over all its envs) as ``n_seconds / h`` env steps
  at the chosen ``h``, where rl_zoo3 knows only ``n_timesteps``;
- turns an entry's ``gamma`` for SB3's algorithms, which is per step at the task's own ``h``, into the per-step
  ``gamma`` of the ``h`` chosen with ``--env-kwargs h:...``;
- lets an ``action_noise`` given with ``-params`` replace the entry's ``noise_type`` / ``noise_std`` (rl_zoo3
  would build the entry's noise over it, silently), and refuses both in one place;
- refuses, before anything is built, entries with keys the algorithm does not take, config files without an
  entry for the env, and action spaces the package's algorithms cannot use;
- tunes on a database storage with Optuna's heartbeat, so that the trial of a worker that died is failed
  (once) instead of running forever, and opens a fresh database with retries when workers race to create it.

:func:`experiment_manager` builds the same manager without the command line, for the sweep's cells.
"""

from __future__ import annotations

import ast
import math
import os
from collections import OrderedDict
from collections.abc import Container
from pathlib import Path
from typing import Any

import optuna
from gymnasium import spaces
from rl_zoo3.callbacks import SaveVecNormalizeCallback
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from rl_zoo3.utils import ALGOS, get_callback_list
from stable_baselines3.common.vec_env import VecEnv

from sb3_ct.common.evaluation import IntegralReturnEvalCallback
from sb3_ct.common.noise import make_action_noise
from sb3_ct.envs import NAMESPACE
from sb3_ct.envs.robotics import native_step_size
from sb3_ct.zoo.hyperparams_opt import HYPERPARAMS_CONVERTER as OWN_CONVERTERS
from sb3_ct.zoo.hyperparams_opt import HYPERPARAMS_SAMPLER as OWN_SAMPLERS
from sb3_ct.zoo.hyperparams_opt import TrialIntegralReturnEvalCallback
from sb3_ct.zoo.registration import (
    ALGORITHMS,
    ZOO_CONFIGS,
    budget_in_steps,
    check_hyperparameters,
    default_config,
    parse_policy_kwargs,
    per_step_gamma,
    stated_discount_rate,
)
from sb3_ct.zoo.storage import WORKER, best_trial_hint, fail_dead_trials, find_trial, load_study, open_storage


def keep_entry_policy_kwargs(entry: dict[str, Any], sampled: dict[str, Any]) -> dict[str, Any]:
    """
    Sampled (or a trial's) hyperparameters whose ``policy_kwargs`` add to the entry's instead of replacing them:
    a sampled ``net_arch`` keeps the entry's ``activation_fn`` (the LQ entries' SiLU). rl_zoo3 replaces the
    whole dict. An entry still written as a string stays a string, so the saved config reads back.

    :param entry: the entry's hyperparameters (``policy_kwargs`` a string or a dict)
    :param sampled: the sampled hyperparameters
    :return: ``sampled`` with the merged ``policy_kwargs``
    """
    if "policy_kwargs" not in sampled or "policy_kwargs" not in entry:
        return sampled
    base, update = entry["policy_kwargs"], sampled["policy_kwargs"]
    if isinstance(base, str):
        try:
            ast.literal_eval(repr(update))  # plain values only (net_arch), so the string evaluates back
            merged: str | dict[str, Any] = f"dict({base}, **{update!r})"
        except (ValueError, SyntaxError):
            merged = {**parse_policy_kwargs(base), **update}
    else:
        merged = {**base, **update}
    return {**sampled, "policy_kwargs": merged}


def replace_entry_noise(hyperparams: dict[str, Any], action_noise: Any, keep: Container[str] = ()) -> dict[str, Any]:
    """
    Put ``action_noise`` (a trial's, or the command line's) in place of the entry's exploration noise, in place:
    the entry's ``noise_type`` / ``noise_std`` go (rl_zoo3 would build their noise over ``action_noise``), and
    without any noise its ``centred_test_function`` (which centres the test function on the noise's law).

    :param hyperparams: the entry's hyperparameters
    :param action_noise: the new ``action_noise`` (an SB3 ``ActionNoise`` or ``None``)
    :param keep: keys not to remove (set on the command line with the new noise)
    :return: the removed keys and their values
    """
    dropped = ["noise_type", "noise_std"]
    if action_noise is None:
        dropped.append("centred_test_function")
    removed = {key: hyperparams.pop(key) for key in dropped if key in hyperparams and key not in keep}
    hyperparams["action_noise"] = action_noise
    return removed


class ContinuousTimeExperimentManager(ExperimentManager):
    """rl_zoo3's ``ExperimentManager`` with the changes listed in the module docstring; used by ``sb3-ct-train``."""

    # seconds between a running trial's heartbeats, and of silence after which it is failed (database storages);
    # sb3-ct-train's --heartbeat-interval and --grace-period
    heartbeat_interval = 60
    grace_period = 180
    # trials of this run pruned because learn() ended before their actor's first update
    untrained_trials = 0

    def scores_integral_return(self) -> bool:
        """Whether evaluation and tuning score the integral return: the package's algorithms, or the package's envs."""
        return self.algo in ALGORITHMS or self.env_name.gym_id.startswith(f"{NAMESPACE}/")

    # ---- hyperparameters -------------------------------------------------------------------------------------

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        self._check_config_has_entry()
        trial_id, self.trial_id = self.trial_id, None  # the trial is applied below (rl_zoo3 skips trial 0)
        # rl_zoo3 replaces an entry's env_kwargs by --env-kwargs as a whole (an LQ problem's coefficients would drop
        # the entry's time_features); here they are merged, --env-kwargs winning key by key
        command_line_env_kwargs, self.env_kwargs = self.env_kwargs, {}
        try:
            hyperparams, _ = super().read_hyperparameters()
        finally:
            self.trial_id = trial_id
            self.env_kwargs = command_line_env_kwargs
        if "env_kwargs" in hyperparams:
            hyperparams["env_kwargs"] = {**hyperparams["env_kwargs"], **command_line_env_kwargs}
            if self._eval_env_kwargs_args is None:  # the eval env is the training env (rl_zoo3's default)
                self.eval_env_kwargs = hyperparams["env_kwargs"]
        if trial_id is not None:
            hyperparams.update(keep_entry_policy_kwargs(hyperparams, self._trial_hyperparameters(trial_id, hyperparams)))
            hyperparams.update(self.custom_hyperparams or {})
        elif self.storage and self.study_name and not self.optimize_hyperparameters:
            print(
                f"--storage and --study-name without --trial-id: training with the hyperparameters of {self.config}, "
                f"not a trial's. {best_trial_hint(load_study(self.storage, self.study_name))}"
            )
        self._resolve_action_noise(hyperparams)
        if "n_seconds" in hyperparams:
            if "n_seconds" in (self.custom_hyperparams or {}):  # -params n_seconds:... replaces the entry's budget
                hyperparams.pop("n_timesteps", None)
            h, n_seconds = self._step_size(hyperparams), hyperparams["n_seconds"]
            hyperparams = budget_in_steps(hyperparams, h, str(self.config))
            if self.n_timesteps <= 0:
                print(f"n_seconds={n_seconds}: training for {hyperparams['n_timesteps']} env steps of h={h} s")
        self._convert_gamma(hyperparams)
        if self.algo in ALGORITHMS or Path(str(self.config)).resolve().parent == ZOO_CONFIGS.resolve():
            check_hyperparameters(self.algo, hyperparams, str(self.config))
        saved_hyperparams = OrderedDict([(key, hyperparams[key]) for key in sorted(hyperparams.keys())])
        return hyperparams, saved_hyperparams

    def _resolve_action_noise(self, hyperparams: dict[str, Any]) -> None:
        """
        ``action_noise`` and ``noise_type`` in one set of hyperparameters: rl_zoo3 builds ``noise_type``'s noise over
        whatever ``action_noise`` says, so ``-params action_noise:None`` on an entry with ``noise_type`` would
        train with the entry's noise, silently. An ``action_noise`` from the command line replaces the entry's noise
        (:func:`replace_entry_noise`, said so); both in the entry, or both on the command line, are an error.
        """
        command_line = self.custom_hyperparams or {}
        if "action_noise" in command_line and command_line.get("noise_type") is None:
            removed = replace_entry_noise(hyperparams, command_line["action_noise"], keep=command_line)
            if removed:
                replaced = ", ".join(f"{key}={value!r}" for key, value in removed.items())
                print(f"action_noise={command_line['action_noise']!r} from the command line replaces the entry's {replaced}")
            return
        if "action_noise" not in hyperparams or hyperparams.get("noise_type") is None:
            return
        where = "on the command line" if "noise_type" in command_line else f"in the entry of {self.config}"
        raise ValueError(
            f"action_noise={hyperparams['action_noise']!r} and noise_type={hyperparams['noise_type']!r} are both set "
            f"{where}, and rl_zoo3 would train with noise_type's noise: keep one of them (-params noise_type:None "
            "drops the entry's noise_type)."
        )

    def _training_env_kwargs(self, hyperparams: dict[str, Any]) -> dict[str, Any]:
        """The training env's kwargs: the entry's merged with ``--env-kwargs``, or ``--env-kwargs`` alone."""
        return hyperparams.get("env_kwargs") or self.env_kwargs or {}

    def _step_size(self, hyperparams: dict[str, Any]) -> float:
        """The training env's ``h``: ``env_kwargs``'s, or the env's own."""
        env_kwargs = self._training_env_kwargs(hyperparams)
        return float(env_kwargs["h"]) if "h" in env_kwargs else native_step_size(self.env_name.gym_id)

    def _trial_hyperparameters(self, trial_id: int, hyperparams: dict[str, Any]) -> dict[str, Any]:
        if not (self.storage and self.study_name):
            raise ValueError(f"--trial-id {trial_id} needs the study it belongs to: pass --storage and --study-name.")
        trial, hint = find_trial(self.storage, self.study_name, trial_id)
        converted = HYPERPARAMS_CONVERTER[self.algo](trial.params)
        if "action_noise" in converted:
            # the trial ran without noise: the entry's noise must not bring it back
            replace_entry_noise(hyperparams, converted["action_noise"])
        elif "noise_type" in converted:
            # rl_zoo3 builds the trial's noise_type; the entry's own action_noise and its settings go
            replace_entry_noise(hyperparams, None, keep=("centred_test_function",))
            del hyperparams["action_noise"]
        state = trial.state.name.lower()
        score = "" if trial.value is None else f", score {trial.value:.6g}"
        print(f"Retraining with trial {trial_id} of study {self.study_name!r} ({state}{score}): {converted}. {hint}")
        return converted

    def _convert_gamma(self, hyperparams: dict[str, Any]) -> None:
        """
        SB3's per-step ``gamma`` on the package's envs: ``exp(-beta h)`` with the env's own rate where it states one
        (the LQ envs' ``beta``), else the entry's ``gamma`` (per step at the task's own ``h``) at the chosen ``h``.
        """
        if self.algo in ALGORITHMS or not self.env_name.gym_id.startswith(f"{NAMESPACE}/"):
            return
        env_kwargs = self._training_env_kwargs(hyperparams)
        h = self._step_size(hyperparams)
        rate = stated_discount_rate(self.env_name.gym_id, env_kwargs)
        if "gamma" in (self.custom_hyperparams or {}):
            print(f"Using gamma={hyperparams['gamma']} from --hyperparams as the per-step discount at h={h}.")
            return
        if rate is not None:
            hyperparams["gamma"] = math.exp(-rate * h)
            print(f"gamma={hyperparams['gamma']:.6g} per step: the env's discount rate {rate:g} per second at h={h}.")
            return
        if "h" not in env_kwargs:
            return
        entry_gamma = hyperparams.get("gamma", 0.99)
        hyperparams["gamma"] = per_step_gamma(self.env_name.gym_id, entry_gamma, h)
        print(
            f"gamma={entry_gamma} is per step at {self.env_name.gym_id}'s own step size; at h={h} the "
            f"same discount rate is gamma={hyperparams['gamma']:.6g} per step."
        )

    def _check_config_has_entry(self) -> None:
        if not str(self.config).endswith((".yml", ".yaml")):
            return
        import yaml

        path = Path(self.config)
        if not path.is_file():
            raise FileNotFoundError(f"Hyperparameter file {path} does not exist: pass an existing file to --conf-file.")
        with open(path) as file:
            entries = yaml.safe_load(file) or {}
        if not isinstance(entries, dict):
            raise ValueError(f"{path} must map env IDs (or 'default') to hyperparameters, got {type(entries).__name__}.")
        if self.env_name.gym_id not in entries and "default" not in entries:
            raise ValueError(
                f"{path} has no entry for {self.env_name.gym_id} and no 'default' entry: "
                f"add one (its keys: {', '.join(sorted(entries)) or 'none'})."
            )

    def _preprocess_action_noise(
        self, hyperparams: dict[str, Any], saved_hyperparams: dict[str, Any], env: VecEnv
    ) -> dict[str, Any]:
        if self.algo in ALGORITHMS:
            ALGORITHMS[self.algo].check_spaces(env.observation_space, env.action_space)  # type: ignore[attr-defined]
        elif hyperparams.get("noise_type") is not None and not isinstance(env.action_space, spaces.Box):
            raise ValueError(
                f"The entry for {self.env_name.gym_id} asks for {hyperparams['noise_type']} action noise, which needs a "
                f"continuous (Box) action space, not {env.action_space}: remove noise_type, or pick another env."
            )
        if str(hyperparams.get("noise_type", "")).strip() == "white":  # the package's; rl_zoo3 builds the others
            assert isinstance(env.action_space, spaces.Box)
            hyperparams["action_noise"] = make_action_noise("white", hyperparams.pop("noise_std"), env.action_space.shape[0])
            del hyperparams["noise_type"]
            self.n_actions = env.action_space.shape[0]
        return super()._preprocess_action_noise(hyperparams, saved_hyperparams, env)

    # ---- evaluation and tuning -------------------------------------------------------------------------------

    def create_callbacks(self) -> None:
        if not self.scores_integral_return():
            super().create_callbacks()
            return
        eval_freq, self.eval_freq = self.eval_freq, 0  # rl_zoo3's callbacks, without its EvalCallback
        super().create_callbacks()
        self.eval_freq = eval_freq
        if self.eval_freq > 0 and not self.optimize_hyperparameters:
            self.eval_freq = max(self.eval_freq // self.n_envs, 1)  # calls are vector env steps
            if self.verbose > 0:
                print("Creating test environment (scored by the integral return)")
            self.callbacks.append(
                IntegralReturnEvalCallback(
                    self.create_envs(self.n_eval_envs, eval_env=True),
                    callback_on_new_best=SaveVecNormalizeCallback(save_freq=1, save_path=self.params_path),
                    best_model_save_path=self.save_path,
                    n_eval_episodes=self.n_eval_episodes,
                    log_path=self.save_path,
                    eval_freq=self.eval_freq,
                    deterministic=self.deterministic_eval,
                )
            )

    def hyperparameters_optimization(self) -> None:
        try:
            self._optimize()
        except ValueError as error:
            if "No trials are completed yet" not in str(error):
                raise
            # rl_zoo3 asks for the best trial of a study whose every trial was pruned: say why instead
            untrained = f" ({self.untrained_trials} of this run's because their actor never took a step)"
            raise SystemExit(
                f"No trial of the study finished: all were pruned{untrained if self.untrained_trials else ''}. Train "
                "each trial longer (-n), or lower critic_warmup_steps or learning_starts (-params), or prune less "
                "(--pruner none)."
            ) from error

    def _optimize(self) -> None:
        if self.storage is None:
            super().hyperparameters_optimization()
            return
        # creates a fresh database's tables (retrying when workers race to do so) and, on a database, turns on
        # Optuna's heartbeat, so that a dead worker's trial is failed, not left running forever
        storage = open_storage(self.storage, self.heartbeat_interval, self.grace_period)
        if self.study_name is not None and self.study_name in optuna.get_all_study_names(storage):
            fail_dead_trials(optuna.load_study(study_name=self.study_name, storage=storage))
        if self.storage.endswith(".log"):
            super().hyperparameters_optimization()
            return
        # rl_zoo3 hands its storage string to optuna.create_study; hand it the storage with the heartbeat instead
        create_study = optuna.create_study

        def create_study_on_storage(*args: Any, **kwargs: Any) -> optuna.Study:
            return create_study(*args, **{**kwargs, "storage": storage})

        optuna.create_study = create_study_on_storage  # type: ignore[assignment]
        try:
            super().hyperparameters_optimization()
        finally:
            optuna.create_study = create_study  # type: ignore[assignment]

    def objective(self, trial: optuna.Trial) -> float:
        if not self.scores_integral_return() or self.algo == "ars":
            return super().objective(trial)
        kwargs = self._hyperparams.copy()
        additional_args = {
            "using_her_replay_buffer": False,
            "her_kwargs": kwargs.get("replay_buffer_kwargs", {}),
            "policy": kwargs.get("policy"),  # the samplers leave out the width of fixed-form policies
        }
        sampled = HYPERPARAMS_SAMPLER[self.algo](trial, self.n_actions, self.n_envs, additional_args)
        if "action_noise" in sampled:  # the trial's noise in place of the entry's, and of its settings
            replace_entry_noise(kwargs, sampled["action_noise"])
        kwargs.update(keep_entry_policy_kwargs(kwargs, sampled))
        trial.set_user_attr("hyperparameters", {key: repr(value) for key, value in sorted(sampled.items())})
        trial.set_user_attr("worker", WORKER)  # who ran it, in a shared study
        env = self.create_envs(self.n_envs, no_log=True)
        model = ALGOS[self.algo](
            env=env,
            tensorboard_log=None,
            seed=None,  # as rl_zoo3: trials are not seeded
            verbose=self.verbose if self.verbose >= 2 else 0,
            device=self.device,
            **kwargs,
        )
        eval_env = self.create_envs(n_envs=self.n_eval_envs, eval_env=True)
        path = None
        if self.optimization_log_path is not None:
            path = os.path.join(self.optimization_log_path, f"trial_{trial.number!s}")
        eval_callback = TrialIntegralReturnEvalCallback(
            eval_env,
            trial,
            best_model_save_path=path,
            log_path=path,
            n_eval_episodes=self.n_eval_episodes,
            eval_freq=max(int(self.n_timesteps / self.n_evaluations) // self.n_envs, 1),
            deterministic=self.deterministic_eval,
        )
        callbacks = [*get_callback_list({"callback": self.specified_callbacks}), eval_callback]
        try:
            model.learn(self.n_timesteps, callback=callbacks)
        except (AssertionError, ValueError) as error:  # as rl_zoo3: hyperparameters that diverge are pruned
            print(f"Trial {trial.number} pruned: {error}\nSampled hyperparameters: {sampled}")
            raise optuna.exceptions.TrialPruned() from error
        finally:
            env.close()
            eval_env.close()
        if getattr(model, "actor_updates", None) == 0:
            # its score is the initial policy's, whatever it sampled: it must not win the study
            trial.set_user_attr("pruned_because", f"the actor never took a step ({model._n_updates} gradient steps)")
            self.untrained_trials += 1
            print(
                f"Trial {trial.number} pruned: learn() ended before its actor's first update ({model._n_updates} "
                f"gradient steps, critic_warmup_steps={model.critic_warmup_steps}): train longer (-n) or lower "  # type: ignore[attr-defined]
                "critic_warmup_steps or learning_starts."
            )
            raise optuna.exceptions.TrialPruned()
        if eval_callback.is_pruned:
            raise optuna.exceptions.TrialPruned()
        return eval_callback.last_mean_reward


def experiment_manager(
    algo: str,
    env_id: str,
    log_folder: str | os.PathLike,
    n_timesteps: int,
    seed: int,
    hyperparams: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    verbose: int = 0,
) -> ContinuousTimeExperimentManager:
    """
    The experiment manager that ``sb3-ct-train --algo <algo> --env <env_id> -n <n_timesteps> --seed <seed>
    --hyperparams ... --env-kwargs ... -f <log_folder> --eval-freq -1`` builds, for code that trains through
    the same config -> env -> model path without the command line (the sweep's cells). Call
    ``setup_experiment()`` for the model; ``callbacks`` then holds the entry's callbacks.

    :param algo: the algorithm's name (``ctddpg``, ``ddpg``, ...); its entry is read from ``zoo_configs/<algo>.yml``
    :param env_id: the env's Gymnasium ID
    :param log_folder: where rl_zoo3 writes the run's folder (``config.yml``, ``args.yml``, monitor files)
    :param n_timesteps: the training budget in env steps (replaces the entry's ``n_timesteps``)
    :param seed: the seed of the env and the model
    :param hyperparams: overrides of the entry, as ``--hyperparams`` gives them
    :param env_kwargs: the env's kwargs, as ``--env-kwargs`` gives them (merged over the entry's ``env_kwargs``,
        these winning key by key)
    :param verbose: the model's verbosity
    """
    import argparse

    register()
    args = argparse.Namespace(
        algo=algo, env=env_id, n_timesteps=n_timesteps, seed=seed, hyperparams=hyperparams, env_kwargs=env_kwargs
    )
    return ContinuousTimeExperimentManager(
        args,
        algo,
        env_id,
        str(log_folder),
        n_timesteps=n_timesteps,
        eval_freq=-1,
        hyperparams=hyperparams,
        env_kwargs=env_kwargs,
        seed=seed,
        verbose=verbose,
        config=str(default_config(algo)),
    )


def register() -> None:
    """Register this package's algorithms, samplers and experiment manager with rl_zoo3 (idempotent)."""
    import rl_zoo3.train

    ALGOS.update(ALGORITHMS)
    HYPERPARAMS_SAMPLER.update(OWN_SAMPLERS)
    HYPERPARAMS_CONVERTER.update(OWN_CONVERTERS)
    rl_zoo3.train.ExperimentManager = ContinuousTimeExperimentManager  # type: ignore[misc]

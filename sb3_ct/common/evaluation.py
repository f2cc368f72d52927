"""
Evaluation in continuous time: SB3's ``evaluate_policy`` and ``EvalCallback`` scoring the integral return.

SB3's evaluation sums the rewards of an episode. Here rewards are *rates* (docs/environments.md), so that
sum depends on the step size ``h`` (the same Pendulum policy scores about 5x lower at ``h = 0.01`` than at
``h = 0.05``) and misses the terminal payoff ``g(x_T)`` (every policy scores 0 on the model-aware LQ
problem, whose only reward it is). The score here is the integral return that training logs::

    sum_k exp(-beta t_k) r_k h + exp(-beta T) g(x_T)        (discounted, ``integral_return``)
    sum_k r_k h + g(x_T)                                     (``undiscounted_return``)

computed by the one recorder, :class:`~sb3_ct.common.integral_return.VecIntegralReturn`, for any model
with SB3's ``predict`` (the package's algorithms, SB3's, a policy) on any env with a ``dt`` attribute.
"""

from __future__ import annotations

import math
import os
import warnings
from typing import Any, Literal, overload

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, sync_envs_normalization

from sb3_ct.common.integral_return import INTEGRAL_EPISODE_KEY, VecIntegralReturn
from sb3_ct.common.timing import DISCOUNT_RATE_ATTRIBUTE, env_attribute


def integral_return_rates(
    model: Any, env: VecEnv, dt: float | None = None, discount_rate: float | None = None
) -> tuple[float, float]:
    """
    The step size ``h`` and the discount rate ``beta`` with which episodes of ``env`` are scored.

    ``h`` is the evaluation env's own step size (a policy trained at one ``h`` is scored at the ``h`` it
    runs at), else the model's ``dt``. ``beta`` is the evaluation env's own discount rate where it states
    one (its ``discount_rate`` attribute, the LQ envs' ``beta``: the rate of their exact values), else the
    model's ``discount_rate``; for SB3's algorithms, whose discount is a per-step ``gamma``, it is
    ``-ln(gamma) / h_train`` with ``h_train`` the step size of the model's training env (else ``h``).

    :param model: the model (or policy) being evaluated
    :param env: the evaluation env
    :param dt: step size in seconds, overrides the env's
    :param discount_rate: discount rate per second, overrides the env's and the model's
    :return: ``(dt, discount_rate)``
    """
    model_dt = getattr(model, "dt", None)
    if dt is None:
        dt = env_attribute(env, "dt")
    if dt is None:
        dt = model_dt
    if dt is None:
        raise ValueError(
            f"The integral return needs the env's step size h, but {type(env).__name__} has no `dt` attribute and the "
            "model none either: pass dt=<seconds per step>, or use an env of sb3_ct.envs."
        )
    if discount_rate is None:
        discount_rate = env_attribute(env, DISCOUNT_RATE_ATTRIBUTE)
    if discount_rate is None:
        discount_rate = getattr(model, "discount_rate", None)
    if discount_rate is None:
        gamma = getattr(model, "gamma", None)
        if gamma is None:
            raise ValueError(
                f"{type(model).__name__} has neither a discount_rate nor a gamma: pass discount_rate=<rate per second> "
                "(0 for the undiscounted return)."
            )
        training_env = model.get_env() if hasattr(model, "get_env") else None
        training_dt = env_attribute(training_env, "dt") if training_env is not None else None
        discount_rate = -math.log(gamma) / float(training_dt if training_dt is not None else dt)
    return float(dt), float(discount_rate)


def check_eval_spaces(model: Any, env: VecEnv) -> None:
    """
    Refuse an evaluation env whose spaces differ from those the model was trained on: SB3's ``predict`` scales
    actions into the model's action box (the env would clip or accept them), so other bounds or observations
    would score another policy without a word.
    """
    for kind in ("action", "observation"):
        trained, evaluated = getattr(model, f"{kind}_space", None), getattr(env, f"{kind}_space", None)
        if trained is None or evaluated is None or trained == evaluated:
            continue
        raise ValueError(
            f"{type(model).__name__} was trained on the {kind} space {trained}, but the evaluation env's is {evaluated}: "
            "make the evaluation env with the training env's kwargs (action_bound, time_features, ...)."
        )


@overload
def evaluate_integral_return(
    model: Any,
    env: gym.Env | VecEnv,
    n_eval_episodes: int = ...,
    deterministic: bool = ...,
    render: bool = ...,
    dt: float | None = ...,
    discount_rate: float | None = ...,
    return_episode_returns: Literal[False] = ...,
) -> tuple[float, float]: ...


@overload
def evaluate_integral_return(
    model: Any,
    env: gym.Env | VecEnv,
    n_eval_episodes: int = ...,
    deterministic: bool = ...,
    render: bool = ...,
    dt: float | None = ...,
    discount_rate: float | None = ...,
    *,
    return_episode_returns: Literal[True],
) -> list[dict[str, float]]: ...


def evaluate_integral_return(
    model: Any,
    env: gym.Env | VecEnv,
    n_eval_episodes: int = 10,
    deterministic: bool = True,
    render: bool = False,
    dt: float | None = None,
    discount_rate: float | None = None,
    return_episode_returns: bool = False,
) -> tuple[float, float] | list[dict[str, float]]:
    """
    Run the policy for ``n_eval_episodes`` episodes and score each by its integral return, as SB3's
    ``evaluate_policy`` does with the sum of rewards. The episodes are divided evenly among the envs of a
    vector env (SB3's unbiased division); the env is reset first.

    :param model: anything with SB3's ``predict`` (an algorithm or a policy)
    :param env: the evaluation env (a Gymnasium env or a vector env), with a ``dt`` attribute
    :param n_eval_episodes: number of episodes (for an ``LQVecEnv``: its ``num_envs`` runs each path once)
    :param deterministic: use the deterministic action
    :param render: render the env after each step
    :param dt: step size ``h`` in seconds (default: the env's, see :func:`integral_return_rates`)
    :param discount_rate: discount rate ``beta`` per second (default: the env's, else the model's; see
        :func:`integral_return_rates`)
    :param return_episode_returns: return one dict per episode instead of the mean and standard deviation
    :return: mean and standard deviation of the (discounted) integral return; with
        ``return_episode_returns``, one dict per episode with ``integral_return``, ``undiscounted_return``,
        ``plain_return`` (the sum of reward rates, SB3's score) and ``length`` (steps)
    """
    if not isinstance(env, VecEnv):
        env = DummyVecEnv([lambda: env])  # type: ignore[list-item, return-value]
    if n_eval_episodes < 1:
        raise ValueError(f"n_eval_episodes must be at least 1, got {n_eval_episodes}.")
    check_eval_spaces(model, env)
    dt, discount_rate = integral_return_rates(model, env, dt, discount_rate)
    recorder = VecIntegralReturn(env, dt, discount_rate)
    n_envs = env.num_envs
    counts = np.zeros(n_envs, dtype=int)
    targets = np.array([(n_eval_episodes + i) // n_envs for i in range(n_envs)], dtype=int)
    episodes: list[dict[str, float]] = []
    observations = recorder.reset()
    states = None
    episode_starts = np.ones(n_envs, dtype=bool)
    while (counts < targets).any():
        actions, states = model.predict(observations, state=states, episode_start=episode_starts, deterministic=deterministic)
        observations, _, dones, infos = recorder.step(actions)
        episode_starts = dones
        for index in np.flatnonzero(dones):
            if counts[index] < targets[index]:
                episodes.append(dict(infos[index][INTEGRAL_EPISODE_KEY]))
                counts[index] += 1
        if render:
            env.render()
    if return_episode_returns:
        return episodes
    returns = [episode["integral_return"] for episode in episodes]
    return float(np.mean(returns)), float(np.std(returns))


class IntegralReturnEvalCallback(EvalCallback):
    """
    SB3's ``EvalCallback`` scored by the integral return (see :func:`evaluate_integral_return`): it keeps
    ``best_model.zip`` by the mean integral return, and logs

    - ``eval/mean_integral_return``, ``eval/std_integral_return`` (discounted with the model's rate),
    - ``eval/mean_undiscounted_return``,
    - ``eval/mean_reward`` (SB3's key: the plain sum of reward rates) and ``eval/mean_ep_length``.

    ``last_mean_reward`` and ``best_mean_reward`` hold integral returns, so callbacks that read them
    (``StopTrainingOnRewardThreshold``, rl_zoo3's pruning) compare integral returns. ``evaluations.npz``
    holds SB3's arrays (``results`` are integral returns) plus ``undiscounted_results`` and ``plain_results``.

    :param eval_env: the evaluation env, with a ``dt`` attribute
    :param callback_on_new_best: callback to trigger on a new best mean integral return
    :param callback_after_eval: callback to trigger after every evaluation
    :param n_eval_episodes: episodes per evaluation
    :param eval_freq: evaluate every ``eval_freq`` calls of the callback (vector env steps)
    :param log_path: folder for ``evaluations.npz``
    :param best_model_save_path: folder for ``best_model.zip``
    :param deterministic: use the deterministic action
    :param render: render the env during evaluation
    :param verbose: 0 silent, 1 prints each evaluation
    :param discount_rate: discount rate per second (default: the env's, else the model's; see :func:`integral_return_rates`)
    """

    def __init__(
        self,
        eval_env: gym.Env | VecEnv,
        callback_on_new_best: BaseCallback | None = None,
        callback_after_eval: BaseCallback | None = None,
        n_eval_episodes: int = 5,
        eval_freq: int = 10000,
        log_path: str | None = None,
        best_model_save_path: str | None = None,
        deterministic: bool = True,
        render: bool = False,
        verbose: int = 1,
        discount_rate: float | None = None,
    ):
        super().__init__(
            eval_env,
            callback_on_new_best=callback_on_new_best,
            callback_after_eval=callback_after_eval,
            n_eval_episodes=n_eval_episodes,
            eval_freq=eval_freq,
            log_path=log_path,
            best_model_save_path=best_model_save_path,
            deterministic=deterministic,
            render=render,
            verbose=verbose,
        )
        self.discount_rate = discount_rate
        self.evaluations_undiscounted: list[list[float]] = []
        self.evaluations_plain: list[list[float]] = []

    def _init_callback(self) -> None:
        # SB3's set-up, whose check of the env types is made here less the recorder that the package's
        # algorithms wrap their training env in
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
            super()._init_callback()
        training_env = self._training_env_below_recorder()
        if not isinstance(training_env, type(self.eval_env)):
            warnings.warn(f"Training and eval env are not of the same type {training_env} != {self.eval_env}")
        # fail now, not mid-run
        check_eval_spaces(self.model, self.eval_env)
        integral_return_rates(self.model, self.eval_env, discount_rate=self.discount_rate)

    def _training_env_below_recorder(self) -> VecEnv:
        """The training env under the integral-return recorder that the package's algorithms wrap it in."""
        training_env = self.training_env
        while isinstance(training_env, VecIntegralReturn):
            training_env = training_env.venv
        return training_env

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        if self.model.get_vec_normalize_env() is not None:
            # SB3 walks both wrapper chains side by side: the recorder has no counterpart on the eval env
            sync_envs_normalization(self._training_env_below_recorder(), self.eval_env)
        episodes = evaluate_integral_return(
            self.model,
            self.eval_env,
            n_eval_episodes=self.n_eval_episodes,
            deterministic=self.deterministic,
            render=self.render,
            discount_rate=self.discount_rate,
            return_episode_returns=True,
        )

        def column(key: str) -> list[float]:
            return [float(episode[key]) for episode in episodes]

        returns, lengths = column("integral_return"), column("length")
        mean_return, std_return = float(np.mean(returns)), float(np.std(returns))
        self.last_mean_reward = mean_return
        if self.log_path is not None:
            self.evaluations_timesteps.append(self.num_timesteps)
            self.evaluations_results.append(returns)
            self.evaluations_length.append([int(length) for length in lengths])
            self.evaluations_undiscounted.append(column("undiscounted_return"))
            self.evaluations_plain.append(column("plain_return"))
            np.savez(
                self.log_path,
                timesteps=self.evaluations_timesteps,
                results=self.evaluations_results,
                ep_lengths=self.evaluations_length,
                undiscounted_results=self.evaluations_undiscounted,
                plain_results=self.evaluations_plain,
            )
        if self.verbose >= 1:
            print(
                f"Eval num_timesteps={self.num_timesteps}, integral return={mean_return:.4g} +/- {std_return:.2g} "
                f"(episode length {np.mean(lengths):.0f} steps)"
            )
        self.logger.record("eval/mean_integral_return", mean_return)
        self.logger.record("eval/std_integral_return", std_return)
        self.logger.record("eval/mean_undiscounted_return", float(np.mean(column("undiscounted_return"))))
        self.logger.record("eval/mean_reward", float(np.mean(column("plain_return"))))
        self.logger.record("eval/mean_ep_length", float(np.mean(lengths)))
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)

        continue_training = True
        if mean_return > self.best_mean_reward:
            if self.verbose >= 1:
                print("New best mean integral return!")
            if self.best_model_save_path is not None:
                self.model.save(os.path.join(self.best_model_save_path, "best_model"))
            self.best_mean_reward = mean_return
            if self.callback_on_new_best is not None:
                continue_training = self.callback_on_new_best.on_step()
        if self.callback is not None:
            continue_training = continue_training and self._on_event()
        return continue_training

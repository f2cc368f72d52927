"""
CT-DDPG on LQ problems with exact solutions, several seeds: the gap to the optimum and where the policy is wrong.

    python benchmarks/lq_robustness.py --problems model_agnostic general_1 general_2 --h 1e-2 1e-3 \
        --seeds 0 1 2 --variants ctddpg dau --output docs/figures/lq_robustness.csv

Each run trains with the shipped ``zoo_configs/<algo>.yml`` entry of its env (``sb3_ct/ModelAgnosticLQ-v0``
or ``sb3_ct/LQ-v0``: 8 envs, its ``n_timesteps``), then scores the deterministic policy on 4,096 paths
against the optimal feedback ``a*(t, x)`` run on the same paths (common random numbers: the difference
has a small standard error). ``gap`` is the learned policy's integral return minus the optimal one's on
the Euler grid of ``h`` (0 is optimal). It also prints the policy's error on a grid of ``(t, x)``;
``--save-dir`` keeps the models for ``benchmarks/probes/lq_diagnostics.py`` (where, in time, the gap is lost).

``--eval-every N`` also scores the policy every ``N`` env steps during training (on ``--eval-paths`` paths, the
same paths each time) and writes the gap along training to ``--trajectory-output``: whether a run is still
closing in when its budget ends, or settled, or went wrong at some point.

``general_1`` and ``general_2`` are general LQ problems (every coefficient non-zero, a terminal payoff,
``general_1`` discounted) whose optimal gain and offset vary with time.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch as th
import yaml
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG, CTSPG, DAU
from sb3_ct.common.evaluation import evaluate_integral_return
from sb3_ct.common.noise import make_action_noise
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AGNOSTIC, LQProblem
from sb3_ct.envs.wrappers import TimeFeatureKind
from sb3_ct.zoo.experiment_manager import replace_entry_noise
from sb3_ct.zoo.registration import budget_in_steps, default_config, parse_policy_kwargs

# (env ID of the zoo entry, problem coefficients); the optimal gain goes from -1.06 to -3.41 (general_1),
# from -2.69 to -1.92 (general_2) and from 1.89 to 3.6 (general_3) over [0, T]
PROBLEMS: dict[str, tuple[str, dict[str, float]]] = {
    "model_agnostic": ("sb3_ct/ModelAgnosticLQ-v0", dict(MODEL_AGNOSTIC, beta=0.0)),
    "general_1": ("sb3_ct/LQ-v0", dict(A=-0.5, B=1.0, C=0.2, D=0.3, Q=1.0, R=0.5, S=0.2, G=2.0, w=0.5, beta=0.5)),
    "general_2": ("sb3_ct/LQ-v0", dict(A=0.5, B=0.5, C=0.3, D=0.2, Q=0.5, R=0.2, S=-0.1, G=1.0, w=-0.5, beta=0.0)),
    # chosen on 2026-12-21 after the entry was fixed, as a check on a problem it was not tuned on: the action's
    # drift negative, an unstable state drift, a negative target
    "general_3": ("sb3_ct/LQ-v0", dict(A=0.3, B=-0.8, C=-0.2, D=0.25, Q=0.8, R=0.3, S=-0.15, G=1.5, w=-0.3, beta=0.2)),
}
# algorithm, zoo file, settings over the zoo entry (n_timesteps: the budget, in place of the entry's); the variants
# that lost and their rows are in docs/experiment-log.md
VARIANTS: dict[str, tuple[type, str, dict[str, Any]]] = {
    "ctddpg": (CTDDPG, "ctddpg", {}),
    "dau": (DAU, "dau", {}),
    "ctspg": (CTSPG, "ctspg", {}),
}


class OptimalFeedback:
    """``a*(t, x)`` of an LQ problem, read from the observation ``(x, cos, sin, 1 - t/T)``, with SB3's ``predict``."""

    def __init__(self, problem: LQProblem):
        self.problem = problem

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True) -> tuple[np.ndarray, None]:
        t = (1.0 - obs[:, -1]) * self.problem.T
        return self.problem.optimal_action(t, obs[:, 0]).reshape(-1, 1), None


def optimality_gap(
    model: Any, problem: LQProblem, h: float, time_features: TimeFeatureKind, n_paths: int
) -> tuple[float, float, float]:
    """The deterministic policy's integral return minus ``a*``'s on the same ``n_paths`` paths; both returns."""
    paths = {key: getattr(problem, key) for key in PROBLEM_KEYS}
    learned, optimal = (
        evaluate_integral_return(
            policy,
            LQVecEnv(num_envs=n_paths, h=h, seed=777, time_features=time_features, **paths),
            n_paths,
            discount_rate=problem.beta,
        )[0]
        for policy in (model, OptimalFeedback(problem))
    )
    return learned - optimal, learned, optimal


class ActorAverages:
    """
    Exponential moving averages of the actor's weights, one per rate (per gradient step), kept beside training
    without changing it: whether the policy averaged over its recent iterates ends closer to ``a*`` than the last.
    """

    def __init__(self, model: Any, rates: list[float]):
        self.model = model
        self.averages = {rate: copy.deepcopy(model.actor.state_dict()) for rate in rates}
        self._n_updates = model._n_updates

    def update(self) -> None:
        """Fold in the updates since the last call (``k`` steps at rate ``r`` weigh the current weights ``1 - (1 - r)^k``)."""
        steps = self.model._n_updates - self._n_updates
        if steps == 0:
            return
        self._n_updates = self.model._n_updates
        current = self.model.actor.state_dict()
        with th.no_grad():
            for rate, average in self.averages.items():
                weight = 1.0 - (1.0 - rate) ** steps
                for key, value in average.items():
                    value.lerp_(current[key], weight) if value.is_floating_point() else value.copy_(current[key])

    @contextlib.contextmanager
    def loaded(self, rate: float):
        """The actor holds the average of ``rate`` inside the block, its own weights again after it."""
        own = copy.deepcopy(self.model.actor.state_dict())
        self.model.actor.load_state_dict(self.averages[rate])
        try:
            yield
        finally:
            self.model.actor.load_state_dict(own)


class GapAlongTraining(BaseCallback):
    """
    Score the policy against ``a*`` every ``eval_every`` env steps; the rows hold the gap and the policy's errors,
    and with ``average_rates`` the gap of each moving average of the actor's weights (``gap_average_<rate>``).
    """

    def __init__(
        self,
        problem: LQProblem,
        h: float,
        time_features: TimeFeatureKind,
        eval_every: int,
        n_paths: int,
        average_rates: list[float] | None = None,
    ):
        super().__init__()
        self.problem, self.h, self.time_features = problem, h, time_features
        self.eval_every, self.n_paths = eval_every, n_paths
        self.average_rates = average_rates or []
        self.averages: ActorAverages | None = None
        self.rows: list[dict[str, float]] = []
        self._next = eval_every

    def _on_training_start(self) -> None:
        if self.average_rates and getattr(self.model.policy, "actor_average", None) is not None:
            # the averages are scored by loading them into the live actor, which the package's average would bypass
            raise ValueError(
                "--average-rates averages the live actor, but this variant's predictions already come from the "
                "package's actor average: run a variant with actor_average_rate=None (ctddpg_white_0.02_centred_buffer_300k)."
            )
        # no averages, no per-step work: the actor's weights are read only when there is an average to fold them into
        self.averages = ActorAverages(self.model, self.average_rates) if self.average_rates else None

    def average_gaps(self, n_paths: int) -> dict[str, float]:
        """``gap_average_<rate>``: the gap of each moving average of the actor's weights, on ``n_paths`` paths."""
        if self.averages is None:
            return {}
        self.averages.update()
        gaps = {}
        for rate in self.average_rates:
            with self.averages.loaded(rate):
                gap, _, _ = optimality_gap(self.model, self.problem, self.h, self.time_features, n_paths)
            gaps[f"gap_average_{rate:g}"] = gap
        return gaps

    def _on_step(self) -> bool:
        if self.averages is not None:
            self.averages.update()
        if self.num_timesteps >= self._next:
            self._next += self.eval_every
            gap, _, _ = optimality_gap(self.model, self.problem, self.h, self.time_features, self.n_paths)
            errors = policy_errors(self.model, self.problem, self.h, self.time_features)
            average_gaps = self.average_gaps(self.n_paths)
            self.rows.append(dict(timesteps=self.num_timesteps, gap=gap, **errors, **average_gaps))
            averaged = ", ".join(f"{rate:g} {average_gaps[f'gap_average_{rate:g}']:.4f}" for rate in self.average_rates)
            print(
                f"  {self.num_timesteps} steps: gap {gap:.4f}, wrong signs {errors['wrong_sign']:.3f}, at the bound "
                f"{errors['at_bound']:.2f}, q curvature {errors['q_curvature']:+.3f} (true {errors['true_curvature']:+.3f})"
                + (f"; averaged {averaged}" if averaged else ""),
                flush=True,
            )
        return True


def variant_hyperparams(config: str, env_id: str, h: float, settings: dict[str, Any]) -> dict[str, Any]:
    """
    The entry with a variant's settings over it. A variant that sets its own ``action_noise`` replaces the entry's
    noise as the train command does (:func:`~sb3_ct.zoo.experiment_manager.replace_entry_noise`).
    """
    entry = zoo_entry(config, env_id, h)
    if "action_noise" in settings:
        replace_entry_noise(entry, settings["action_noise"])
    return {**entry, **settings}


def zoo_entry(config: str, env_id: str, h: float) -> dict[str, Any]:
    """The entry's hyperparameters as the algorithm takes them, its budget in env steps at ``h``."""
    entries = yaml.safe_load(default_config(config).read_text())
    hyperparams = budget_in_steps(dict(entries[env_id]), h, f"{config}.yml")
    hyperparams["policy_kwargs"] = parse_policy_kwargs(hyperparams["policy_kwargs"])
    if isinstance(hyperparams.get("window_length"), list):
        hyperparams["window_length"] = tuple(hyperparams["window_length"])
    if hyperparams.get("noise_type") is not None:  # the entry's noise, sized by the algorithm
        hyperparams["action_noise"] = make_action_noise(hyperparams.pop("noise_type"), hyperparams.pop("noise_std"))
    return hyperparams


def advantage_curvature(model: Any, obs: th.Tensor, scaled_actions: th.Tensor, bound: float) -> np.ndarray:
    """
    The advantage network's curvature in the action at ``scaled_actions``, ``d^2 qbar / da^2 / 2`` by central
    differences of 0.1 in the scaled box, in env units (``-(R + D^2 k2)`` for the true ``q``).
    """
    step = 0.1
    with th.no_grad():
        up, down, mid = (model.critic.advantage_rate(obs, scaled_actions + shift) for shift in (step, -step, 0.0))
    return ((up + down - 2 * mid) / step**2 / 2).reshape(-1).numpy() / bound**2


def policy_errors(model: Any, problem: LQProblem, h: float, time_features: TimeFeatureKind) -> dict[str, float]:
    """
    On a grid of ``t`` in ``[0, T)`` and ``x`` in ``[-0.5, 1.5]``: the mean absolute action error, the share of
    wrong signs (where ``|a*| > 0.1``), the share of actions at the bound, and the advantage network's mean
    curvature in the action at the policy's action against the true one (a convex ``q``, curvature > 0, sends
    the actor to the bound; one far too concave keeps the critic's argmax next to the actor).
    """
    times = np.linspace(0.0, problem.T - h, 6)
    states = np.linspace(-0.5, 1.5, 9)
    env = LQVecEnv(num_envs=1, h=h, time_features=time_features, **{key: getattr(problem, key) for key in PROBLEM_KEYS})
    errors, wrong_sign, at_bound, curvature, true_curvature = [], [], [], [], []
    for t in times:
        env._k = round(t / h)
        features = env._obs()[0, 1:]
        obs = np.array([[x, *features] for x in states], dtype=np.float32)
        action, _ = model.predict(obs, deterministic=True)
        optimal = problem.optimal_action(t, states)
        errors.append(np.abs(action[:, 0] - optimal))
        # where a* is about 0 its sign says nothing (the model-agnostic problem's x = 0)
        wrong_sign.append((np.sign(action[:, 0]) != np.sign(optimal))[np.abs(optimal) > 0.1])
        at_bound.append(np.abs(action[:, 0]) > 0.99 * env.action_bound)
        if hasattr(model, "critic") and hasattr(model.critic, "advantage_rate"):
            scaled = th.as_tensor(action / env.action_bound, dtype=th.float32)
            curvature.append(advantage_curvature(model, th.as_tensor(obs), scaled, env.action_bound))
        true_curvature.append(-(problem.R + problem.D**2 * problem.riccati(t)[0]))
    return dict(
        action_error=float(np.mean(errors)),
        wrong_sign=float(np.mean(np.concatenate(wrong_sign))),
        at_bound=float(np.mean(at_bound)),
        q_curvature=float(np.mean(curvature)) if curvature else float("nan"),
        true_curvature=float(np.mean(true_curvature)),
    )


PROBLEM_KEYS = ("A", "B", "C", "D", "Q", "R", "S", "G", "w", "beta", "T", "x_low", "x_high")


def run(
    problem_name: str,
    h: float,
    seed: int,
    variant: str,
    n_timesteps: int | None = None,
    n_eval_paths: int = 4096,
    save_dir: Path | None = None,
    eval_every: int | None = None,
    n_trajectory_paths: int = 1024,
    average_rates: list[float] | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    env_id, coefficients = PROBLEMS[problem_name]
    algorithm, config, settings = VARIANTS[variant]
    hyperparams = variant_hyperparams(config, env_id, h, settings)
    entry_timesteps = hyperparams.pop("n_timesteps")
    total = int(entry_timesteps if n_timesteps is None else n_timesteps)
    n_envs = int(hyperparams.pop("n_envs"))
    policy = hyperparams.pop("policy")
    variant_env_kwargs = hyperparams.pop("env_kwargs", {})
    env_kwargs = dict(h=h, **({} if problem_name == "model_agnostic" else coefficients), **variant_env_kwargs)
    env = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    model = algorithm(policy, env, seed=seed, **hyperparams)  # the env's beta is its discount rate
    problem = env.get_attr("problem")[0]
    time_features = env.get_attr("time_feature_kind")[0]
    trajectory = (
        None
        if eval_every is None
        else GapAlongTraining(problem, h, time_features, eval_every, n_trajectory_paths, average_rates)
    )
    start = time.time()
    model.learn(total, callback=trajectory)
    seconds = time.time() - start
    if save_dir is not None:  # for benchmarks/probes/lq_diagnostics.py
        model.save(save_dir / f"{problem_name}_h{h:g}_{variant}_s{seed}.zip")
    gap, learned, optimal = optimality_gap(model, problem, h, time_features, n_eval_paths)
    averaged_gaps = {} if trajectory is None else trajectory.average_gaps(n_eval_paths)
    run_key = dict(problem=problem_name, h=h, variant=variant, seed=seed, n_timesteps=total)
    trajectory_rows = [] if trajectory is None else [{**run_key, **row} for row in trajectory.rows]
    return dict(
        problem=problem_name,
        h=h,
        variant=variant,
        seed=seed,
        n_timesteps=total,
        gap=gap,
        learned=learned,
        optimal_on_paths=optimal,
        j_star=problem.optimal_value(),
        seconds=seconds,
        **policy_errors(model, problem, h, time_features),
        **averaged_gaps,
    ), trajectory_rows


def read_table(path: Path | None) -> pd.DataFrame:
    return pd.read_csv(path) if path is not None and path.is_file() else pd.DataFrame()


def write_table(table: pd.DataFrame, path: Path) -> None:
    """Write through a temporary file, so that a run stopped while writing leaves the table whole."""
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(f"{path}.{os.getpid()}.tmp", index=False)
    os.replace(f"{path}.{os.getpid()}.tmp", path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--problems", nargs="+", default=list(PROBLEMS), choices=list(PROBLEMS))
    parser.add_argument("--h", nargs="+", type=float, default=[1e-2, 1e-3])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--variants", nargs="+", default=["ctddpg", "dau"], choices=list(VARIANTS))
    parser.add_argument("--n-timesteps", type=int, default=None, help="training steps (default: the zoo entry's)")
    parser.add_argument("--output", type=Path, default=None, help="a CSV table, appended to and resumed from")
    parser.add_argument("--save-dir", type=Path, default=None, help="save each trained model here (lq_diagnostics.py)")
    parser.add_argument("--eval-every", type=int, default=None, help="also score the policy every N env steps")
    parser.add_argument("--eval-paths", type=int, default=1024, help="paths per score along training")
    parser.add_argument(
        "--trajectory-output", type=Path, default=None, help="a CSV table of the gap along training (with --eval-every)"
    )
    parser.add_argument(
        "--average-rates",
        nargs="+",
        type=float,
        default=None,
        help="with --eval-every, also score moving averages of the actor's weights at these rates per gradient step",
    )
    args = parser.parse_args()
    if args.eval_every is not None and args.trajectory_output is None:
        parser.error("--eval-every needs --trajectory-output, the table the gap along training goes to")
    if args.average_rates and args.eval_every is None:
        parser.error("--average-rates needs --eval-every (and --trajectory-output): the averages are kept by that callback")
    th.set_num_threads(1)
    rows = read_table(args.output).to_dict("records")
    for problem_name in args.problems:
        for h in args.h:
            for variant in args.variants:
                for seed in args.seeds:
                    env_id, _ = PROBLEMS[problem_name]
                    _, config, settings = VARIANTS[variant]
                    total = args.n_timesteps or int(variant_hyperparams(config, env_id, h, settings)["n_timesteps"])
                    key = (problem_name, h, variant, seed, total)
                    if any((r["problem"], r["h"], r["variant"], r["seed"], r["n_timesteps"]) == key for r in rows):
                        continue
                    row, trajectory = run(
                        problem_name,
                        h,
                        seed,
                        variant,
                        total,
                        save_dir=args.save_dir,
                        eval_every=args.eval_every,
                        n_trajectory_paths=args.eval_paths,
                        average_rates=args.average_rates,
                    )
                    rows.append(row)
                    print({k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
                    if args.output is not None:
                        write_table(pd.DataFrame(rows), args.output)
                    if trajectory:
                        appended = read_table(args.trajectory_output).to_dict("records") + trajectory
                        write_table(pd.DataFrame(appended), args.trajectory_output)
    table = pd.DataFrame(rows)
    summary = table.groupby(["problem", "h", "variant", "n_timesteps"])["gap"].agg(["mean", "min", "max", "count"])
    print(summary.to_string())


if __name__ == "__main__":
    main()

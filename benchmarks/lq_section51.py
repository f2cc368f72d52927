"""
Reproduce the LQ experiments of Section 5.1 and print the tables.

    python benchmarks/lq_section51.py [--quick] [--output docs/lq_results.md]

Model-aware LQ (``a* = -2.5 (x - 1)``, ``J* = -0.2596003``) at ``h = 1e-3`` and ``h = 1e-5``: the learned
gain against 2.5 and the exact value of the learned (mean) policy against ``J*``, for CT-DDPG with the
linear-quadratic policy class and ``L = 100``, and for Jia & Zhou's q-learning.

Model-agnostic LQ (``a* = -x``, ``J* = 0``) with MLPs of 32 hidden units at ``h = 1e-2`` and ``1e-3``: the
Monte-Carlo integral return (10,000 paths) of CT-DDPG, CT-SPG (``L = 1`` and ``L ~ U[2, 10]``) and DAU.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any, cast

import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG, CTSPG, DAU
from sb3_ct.common.evaluation import evaluate_integral_return
from sb3_ct.ctddpg.lq_policies import LinearFeedbackActor, LinearQuadraticPolicy
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AGNOSTIC, MODEL_AWARE, LQProblem
from sb3_ct.qlearning import QLearningLQ

TRUE_GAIN = MODEL_AWARE["B"] / MODEL_AWARE["D"] ** 2


def markdown_table(rows: list[dict], columns: list[str]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        lines.append("| " + " | ".join(str(row[column]) for column in columns) + " |")
    return "\n".join(lines)


def gain_row(algorithm: str, h: float, episodes: float, gain: float, start: float) -> dict:
    """A row of the model-aware table: the learned gain and the exact value of ``a = -gain (x - w)``."""
    problem = LQProblem(**MODEL_AWARE)
    return dict(
        algorithm=algorithm,
        h=h,
        episodes=f"{episodes:.0f}",
        gain=f"{gain:.3f}",
        gain_error=f"{abs(gain - TRUE_GAIN) / TRUE_GAIN:.1%}",
        value=f"{problem.linear_policy_value(-gain, gain * MODEL_AWARE['w']):.5f}",
        j_star=f"{problem.optimal_value():.5f}",
        seconds=f"{time.time() - start:.0f}",
    )


def learned_gain(model: CTDDPG) -> float:
    return cast(LinearFeedbackActor, model.actor).gain.item()


def model_aware(h: float, quick: bool, seed: int) -> list[dict]:
    problem = LQProblem(**MODEL_AWARE)
    rows = []
    # CT-DDPG, L = 100, one gradient step every `train_freq` vector steps of all paths
    n_paths = 16
    horizon_steps = round(problem.T / h)
    vector_steps = (2_000 if quick else 16_000) if h >= 1e-3 else (20_000 if quick else 200_000)
    train_freq = 1 if h >= 1e-3 else 10
    env = LQVecEnv(num_envs=n_paths, h=h, seed=seed, **MODEL_AWARE)
    model = CTDDPG(
        LinearQuadraticPolicy,
        env,
        learning_rate=3e-3,
        window_length=100,
        # a long fixed window: the gradient through every q of it learned the gain much faster here
        # (2.67 against 0.07 after 256 episodes at h = 1e-3, docs/results.md)
        advantage_gradient="window",
        discount_rate=problem.beta,
        terminal_weight=1.0,
        train_freq=train_freq,
        learning_starts=100 * n_paths,
        policy_kwargs=dict(target=MODEL_AWARE["w"]),
        seed=seed,
    )
    start = time.time()
    model.learn(vector_steps * n_paths)
    rows.append(gain_row("CT-DDPG (L=100)", h, vector_steps * n_paths / horizon_steps, learned_gain(model), start))
    # q-learning: one update per episode of all paths
    n_episodes = (40 if quick else 200) if h >= 1e-3 else (3 if quick else 20)
    env = LQVecEnv(num_envs=256, h=h, seed=seed, **MODEL_AWARE)
    qlearning = QLearningLQ(env, value_learning_rate=0.5, q_learning_rate=10.0, seed=seed)
    start = time.time()
    qlearning.learn(n_episodes, log_interval=0)
    rows.append(gain_row("q-learning (Jia & Zhou)", h, n_episodes * 256, qlearning.gain, start))
    return rows


def model_agnostic(h: float, quick: bool, seed: int, n_eval_paths: int) -> list[dict]:
    updates = 2_000 if quick else 20_000
    n_envs = 8
    common: dict[str, Any] = dict(
        learning_rate=1e-3,
        learning_starts=1000,
        batch_size=256,
        policy_kwargs=dict(net_arch=[32, 32]),
        seed=seed,
        discount_rate=0.0,
    )
    algorithms: dict[str, tuple[type[CTDDPG] | type[CTSPG] | type[DAU], dict[str, Any]]] = {
        "CT-DDPG (L~U[2,10])": (CTDDPG, dict(window_length=(2, 10))),
        "CT-SPG (L=1)": (CTSPG, dict(window_length=1)),
        "CT-SPG (L~U[2,10])": (CTSPG, dict(window_length=(2, 10))),
        "DAU (L=1)": (DAU, {}),
    }
    rows = []
    for name, (algorithm, kwargs) in algorithms.items():
        env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=n_envs, seed=seed, env_kwargs=dict(h=h))
        model = algorithm("MlpPolicy", env, gradient_steps=4, **common, **kwargs)
        start = time.time()
        model.learn(updates // 4 * n_envs + 1000)
        paths = LQVecEnv(num_envs=n_eval_paths, h=h, seed=12345, **MODEL_AGNOSTIC)
        mean, std = evaluate_integral_return(model, paths, n_eval_episodes=n_eval_paths)
        standard_error = std / math.sqrt(n_eval_paths)
        rows.append(
            dict(
                algorithm=name,
                h=h,
                updates=updates,
                integral_return=f"{mean:.4f} ± {standard_error:.1e}",
                j_star="0",
                seconds=f"{time.time() - start:.0f}",
            )
        )
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a small budget, to check that the script runs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-paths", type=int, default=10_000)
    parser.add_argument("--output", type=Path, default=None, help="also write the tables to this markdown file")
    parser.add_argument("--parts", nargs="+", default=["aware", "agnostic"], choices=["aware", "agnostic"])
    args = parser.parse_args()
    th.set_num_threads(1)

    sections = []
    if "aware" in args.parts:
        rows = []
        for h in (1e-3, 1e-5):
            rows += model_aware(h, args.quick, args.seed)
            print(rows[-2:], flush=True)
        columns = ["algorithm", "h", "episodes", "gain", "gain_error", "value", "j_star", "seconds"]
        sections.append("## Model-aware LQ (true gain 2.5)\n\n" + markdown_table(rows, columns))
    if "agnostic" in args.parts:
        rows = []
        for h in (1e-2, 1e-3):
            rows += model_agnostic(h, args.quick, args.seed, args.eval_paths)
        columns = ["algorithm", "h", "updates", "integral_return", "j_star", "seconds"]
        sections.append("## Model-agnostic LQ (J* = 0, MLPs of 32 units)\n\n" + markdown_table(rows, columns))
    report = "\n\n".join(sections)
    print(report)
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(report + "\n")


if __name__ == "__main__":
    main()

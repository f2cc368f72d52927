"""
Does one-step q-learning degrade as h shrinks? Jia & Zhou's q-learning on the model-aware LQ problem
(true gain 2.5), episode-wise against the paper's online one-step update, at equal physical experience.

    python benchmarks/qlearning_step_size.py --h 1e-3 1e-5 --episodes 100 --output results/qlearning_step_size.csv

Variants, all from the same rates ``alpha`` per episode (those of ``benchmarks/lq_section51.py``):
- ``episode``: one update per episode from the sum of ``dq/dpsi delta_k`` over its steps (rate ``alpha``);
- ``step``: after every step, ``(1/h) dq/dpsi delta_k`` with the per-update rate ``eta = alpha h``: the
  updates of an episode add up to the episode-wise one, applied online;
- ``step_fixed_rate``: the same online update with the per-update rate tuned at ``h = 1e-3``
  (``eta = alpha 1e-3``) held fixed at every ``h``, as a discrete-time method keeps its learning rate.

It prints the gain every ``--log-every`` episodes (so whether it was still moving shows) and writes one row
per (variant, h, seed, episode) with the gain and the exact value of the mean policy on the Euler grid; a run
whose parameters overflow stops there with a row marked ``diverged``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd
import torch as th

from sb3_ct.envs.lq import MODEL_AWARE
from sb3_ct.envs.lq_vec import LQVecEnv
from sb3_ct.qlearning import QLearningLQ

TRUE_GAIN = MODEL_AWARE["B"] / MODEL_AWARE["D"] ** 2
VALUE_RATE, Q_RATE = 0.5, 10.0  # per episode
REFERENCE_H = 1e-3  # where the fixed per-update rate was tuned
VARIANTS = ("episode", "step", "step_fixed_rate")


def make_model(variant: str, h: float, n_paths: int, seed: int) -> QLearningLQ:
    env = LQVecEnv(num_envs=n_paths, h=h, seed=seed, **MODEL_AWARE)
    scale = {"episode": 1.0, "step": h, "step_fixed_rate": REFERENCE_H}[variant]
    return QLearningLQ(
        env,
        value_learning_rate=VALUE_RATE * scale,
        q_learning_rate=Q_RATE * scale,
        update="episode" if variant == "episode" else "step",
        seed=seed,
    )


def run(variant: str, h: float, seed: int, n_episodes: int, n_paths: int, log_every: int) -> list[dict]:
    model = make_model(variant, h, n_paths, seed)
    rows, start = [], time.time()
    for episode in range(1, n_episodes + 1):
        try:
            model.learn(1, log_interval=0)
        except FloatingPointError as error:
            print(f"{variant:16s} h={h:g} seed={seed} episode {episode:4d}: {error}", flush=True)
            rows.append(dict(variant=variant, h=h, seed=seed, episode=episode, paths=n_paths, diverged=True))
            break
        if episode % log_every == 0 or episode == n_episodes:
            rows.append(
                dict(
                    variant=variant,
                    h=h,
                    seed=seed,
                    episode=episode,
                    paths=n_paths,
                    gain=model.gain,
                    gain_error=abs(model.gain - TRUE_GAIN) / TRUE_GAIN,
                    exact_value=model.exact_value(h=h),
                    wall_seconds=time.time() - start,
                    diverged=False,
                )
            )
            print(f"{variant:16s} h={h:g} seed={seed} episode {episode:4d}: gain {model.gain:8.3f}", flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--h", type=float, nargs="+", default=[1e-3, 1e-5])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--episodes", type=int, default=100, help="episodes of all paths, the same at every h")
    parser.add_argument("--paths", type=int, default=64, help="paths per episode (one update averages them)")
    parser.add_argument("--log-every", type=int, default=10)
    parser.add_argument("--output", type=Path, default=None, help="CSV of the gains along training")
    args = parser.parse_args()
    th.set_num_threads(1)
    rows = []
    for h in args.h:
        for variant in args.variants:
            if variant == "step_fixed_rate" and h == REFERENCE_H:
                continue  # the same as "step" there
            for seed in args.seeds:
                rows += run(variant, h, seed, args.episodes, args.paths, args.log_every)
    table = pd.DataFrame(rows)
    final = table.sort_values("episode").groupby(["variant", "h", "seed"]).tail(1)
    print(final[["variant", "h", "seed", "episode", "gain", "gain_error", "exact_value", "diverged"]].to_string(index=False))
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.output, index=False)


if __name__ == "__main__":
    main()

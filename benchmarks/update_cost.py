"""
Cost of one gradient step of every algorithm of the robotic benchmark, measured side by side in one process.

    python benchmarks/update_cost.py --env sb3_ct/HalfCheetah-v5 --hidden 256 400 --threads 1

For each network width: SB3's DDPG, TD3 and SAC, and the package's CT-DDPG (windows of 2-10 steps, every later step
evaluated, and 2 drawn), DAU and CT-SPG (``L = 1``), each on a buffer of ``--fill-steps`` random transitions, batch
256; prints the median milliseconds per gradient step over ``--repeats`` calls of ``--gradient-steps`` steps and the
ratio to DDPG's, then the env's cost per step at its native ``h`` and at a 5x smaller one. The machine is shared:
only the ratios measured here together mean much. The sizing of ``sweeps/mujoco_sizing.yml`` reads these numbers.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3 import DDPG, SAC, TD3

import sb3_ct  # noqa: F401  (registers the sb3_ct/... envs)
from sb3_ct import CTDDPG, CTSPG, DAU


def models(env_id: str, hidden: int, fill_steps: int) -> dict[str, Callable[[], Any]]:
    """The algorithms at width ``hidden``, built on demand (the package's without a critic warm-up: whole steps timed)."""

    def common() -> dict[str, Any]:  # a fresh policy_kwargs each time: SB3's algorithms add their own keys to it
        arch = dict(net_arch=[hidden, hidden])
        return dict(batch_size=256, learning_starts=fill_steps, policy_kwargs=arch, verbose=0, seed=0)

    def own() -> dict[str, Any]:
        return dict(critic_warmup_steps=0, **common())

    return {
        "DDPG": lambda: DDPG("MlpPolicy", env_id, **common()),
        "TD3": lambda: TD3("MlpPolicy", env_id, **common()),
        "SAC": lambda: SAC("MlpPolicy", env_id, **common()),
        "CT-DDPG (L 2-10)": lambda: CTDDPG("MlpPolicy", env_id, window_length=(2, 10), **own()),
        "CT-DDPG (L 2-10, 2 later steps)": lambda: CTDDPG(
            "MlpPolicy", env_id, window_length=(2, 10), later_step_samples=2, **own()
        ),
        "DAU": lambda: DAU("MlpPolicy", env_id, **own()),
        "CT-SPG (L = 1)": lambda: CTSPG("MlpPolicy", env_id, **own()),
    }


def ms_per_step(model: Any, fill_steps: int, gradient_steps: int, repeats: int) -> float:
    """Median milliseconds per gradient step after ``fill_steps`` env steps of random actions."""
    model.learn(fill_steps)  # fills the buffer with random actions (learning starts after them)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        model.train(gradient_steps=gradient_steps, batch_size=model.batch_size)
        times.append((time.perf_counter() - start) / gradient_steps * 1e3)
    return statistics.median(times)


def env_step_ms(env_id: str, h: float | None, steps: int = 2000) -> float:
    """Milliseconds per env step of random actions at step size ``h`` (``None``: the native one)."""
    kwargs: dict[str, Any] = {} if h is None else {"h": h}
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    actions = [env.action_space.sample() for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - start) / steps * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="sb3_ct/HalfCheetah-v5")
    parser.add_argument("--hidden", type=int, nargs="+", default=[256, 400])
    parser.add_argument("--fill-steps", type=int, default=2000)
    parser.add_argument("--gradient-steps", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    print(f"{args.env}, batch 256, {args.threads} torch thread(s); median ms per gradient step")
    for hidden in args.hidden:
        costs = {
            name: ms_per_step(build(), args.fill_steps, args.gradient_steps, args.repeats)
            for name, build in models(args.env, hidden, args.fill_steps).items()
        }
        print(f"\n[{hidden}, {hidden}] networks")
        print("| algorithm | ms / step | x DDPG |\n|---|---|---|")
        for name, cost in costs.items():
            print(f"| {name} | {cost:.1f} | {cost / costs['DDPG']:.2f}x |")
    native = gym.make(args.env).unwrapped.dt  # type: ignore[attr-defined]
    for h in (None, native / 5):
        print(f"env step at h = {native if h is None else h:g} s: {env_step_ms(args.env, h):.3f} ms")


if __name__ == "__main__":
    main()

"""
Does the critic's action slope point where the return grows? Train one cell of a sweep file and, at checkpoints,
compare the critic's gradient in the action at ``mu(x)`` (CT-DDPG / DAU: the advantage rate ``qbar``; SB3's
algorithms: ``Q``) with the true one, measured by finite differences on a deterministic MuJoCo task.

    python benchmarks/probes/advantage_slope.py sweeps/mujoco_sizing.yml --algorithm ctddpg --steps 40000

From states of one deterministic episode of ``mu``, each action coordinate is moved by ``+-delta`` for one step,
then ``mu`` is followed for ``horizon`` seconds; the discounted integral returns' difference over the action's
is ``dQ_h / da`` (exact for ``sigma = 0``; ``q``'s slope is that over ``h``). Prints, per checkpoint, the mean and
median cosine between the critic's slope and that one, the share of states where they agree in sign, and the
episode's undiscounted integral return.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

import sb3_ct  # noqa: F401  (registers the envs)
from sb3_ct.envs.robotics import make_ct_env
from sb3_ct.envs.wrappers import TimeFeatures
from sb3_ct.experiments.sweep import SweepSpec, build_cell, select_cells

Snapshot = tuple[np.ndarray, np.ndarray, int]


def _wrappers(env: gym.Env) -> list[gym.Env]:
    chain = [env]
    while isinstance(chain[-1], gym.Wrapper):
        chain.append(chain[-1].env)
    return chain


def restore(env: gym.Env, snapshot: Snapshot) -> np.ndarray:
    """Put ``env`` (made by ``make_ct_env``) in a snapshot's MuJoCo state and time; return the observation."""
    qpos, qvel, steps = snapshot
    env.reset(seed=0)
    base = env.unwrapped
    base.set_state(qpos, qvel)  # type: ignore[attr-defined]
    for wrapper in _wrappers(env):
        if isinstance(wrapper, gym.wrappers.TimeLimit):
            wrapper._elapsed_steps = steps
        if isinstance(wrapper, TimeFeatures):
            wrapper._steps = steps
    features = next(w for w in _wrappers(env) if isinstance(w, TimeFeatures))
    return features.observation(base._get_obs())  # type: ignore[attr-defined]


def episode_snapshots(model, env: gym.Env, every: int, start: int) -> tuple[list[Snapshot], list[np.ndarray], float]:
    """One deterministic episode: snapshots every ``every`` steps from ``start``, and its undiscounted return."""
    obs, _ = env.reset(seed=12345)
    snapshots, observations, total, step, done = [], [], 0.0, 0, False
    base = env.unwrapped
    while not done:
        if step >= start and (step - start) % every == 0:
            snapshots.append((base.data.qpos.copy(), base.data.qvel.copy(), step))  # type: ignore[attr-defined]
            observations.append(obs)
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward) * base.dt  # type: ignore[attr-defined]
        step += 1
        done = terminated or truncated
    return snapshots, observations, total


def true_slopes(model, envs: list[gym.Env], snapshots: list[Snapshot], delta: float, horizons: list[float],
                beta: float, h: float) -> np.ndarray:
    """``(S, d, len(horizons))`` finite-difference ``dQ_h / da`` of each snapshot, every env in lockstep."""
    action_dim = envs[0].action_space.shape[0]
    jobs = [(s, i, sign) for s in range(len(snapshots)) for i in range(action_dim) for sign in (1, -1)]
    obs = np.stack([restore(env, snapshots[s]) for env, (s, _, _) in zip(envs, jobs)])
    first, _ = model.predict(obs, deterministic=True)
    for row, (_, i, sign) in enumerate(jobs):
        first[row, i] += sign * delta
    first = np.clip(first, -1.0, 1.0)
    moved = np.array([first[row, i] for row, (_, i, _) in enumerate(jobs)])
    steps = [round(horizon / h) for horizon in horizons]
    returns = np.zeros((len(jobs), len(horizons)))
    alive = np.ones(len(jobs), dtype=bool)
    actions = first
    for k in range(max(steps)):
        for row, env in enumerate(envs[: len(jobs)]):
            if not alive[row]:
                continue
            obs[row], reward, terminated, truncated, _ = env.step(actions[row])
            for j, n in enumerate(steps):
                if k < n:
                    returns[row, j] += math.exp(-beta * k * h) * float(reward) * h
            alive[row] = not (terminated or truncated)
        actions, _ = model.predict(obs, deterministic=True)
    plus, minus = returns[0::2], returns[1::2]
    spread = (moved[0::2] - moved[1::2])[:, None]
    slopes = (plus - minus) / np.where(spread > 0, spread, np.nan)
    return slopes.reshape(len(snapshots), action_dim, len(horizons))


def critic_slopes(model, observations: list[np.ndarray]) -> np.ndarray:
    """``(S, d)`` gradient in the (scaled) action of the critic at ``mu(x)``."""
    obs = th.as_tensor(np.stack(observations), dtype=th.float32, device=model.device)
    with th.no_grad():
        actions = model.actor(obs) if not hasattr(model.policy, "actor_average") else model.policy._predict(obs, True)
    actions = actions.clone().requires_grad_(True)
    critic = model.critic
    values = critic.advantage_rate(obs, actions) if hasattr(critic, "advantage_rate") else critic.q1_forward(obs, actions)
    values.sum().backward()
    return actions.grad.cpu().numpy()


class SlopeProbe(BaseCallback):
    def __init__(self, task: str, h: float, checkpoints: list[int], horizons: list[float], every: int, delta: float):
        super().__init__()
        self.checkpoints = sorted(checkpoints)
        self.horizons, self.every, self.delta, self.h = horizons, every, delta, h
        self.env = make_ct_env(task.split("/")[-1], h=h)
        self.envs: list[gym.Env] = []
        self.task = task
        self.rows: list[dict] = []

    def _on_step(self) -> bool:
        if self.checkpoints and self.num_timesteps >= self.checkpoints[0]:
            self.checkpoints.pop(0)
            self.probe()
        return True

    def probe(self) -> None:
        snapshots, observations, total = episode_snapshots(self.model, self.env, self.every, start=self.every)
        needed = len(snapshots) * 2 * self.env.action_space.shape[0]
        while len(self.envs) < needed:
            self.envs.append(make_ct_env(self.task.split("/")[-1], h=self.h))
        beta = getattr(self.model, "discount_rate", None)
        if beta is None:
            beta = -math.log(self.model.gamma) / self.h
        true = true_slopes(self.model, self.envs, snapshots, self.delta, self.horizons, beta, self.h)
        learned = critic_slopes(self.model, observations)
        row: dict = {"timesteps": self.num_timesteps, "return": total, "states": len(snapshots),
                     "critic_slope_norm": float(np.linalg.norm(learned, axis=1).mean())}
        for j, horizon in enumerate(self.horizons):
            reference = true[:, :, j]
            keep = np.isfinite(reference).all(axis=1)
            cosine = (learned[keep] * reference[keep]).sum(1) / (
                np.linalg.norm(learned[keep], axis=1) * np.linalg.norm(reference[keep], axis=1) + 1e-12
            )
            sign = (np.sign(learned[keep]) == np.sign(reference[keep])).mean()
            row.update({f"cos_mean_{horizon:g}s": cosine.mean(), f"cos_median_{horizon:g}s": np.median(cosine),
                        f"sign_agree_{horizon:g}s": sign,
                        f"true_slope_norm_{horizon:g}s": float(np.linalg.norm(reference[keep], axis=1).mean())})
        self.rows.append(row)
        print(pd.DataFrame([row]).to_string(index=False, float_format=lambda v: f"{v:.3g}"), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep", type=Path)
    parser.add_argument("--algorithm", required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=40_000)
    parser.add_argument("--checkpoints", type=int, nargs="+", default=[12_000, 20_000, 30_000, 40_000])
    parser.add_argument("--horizons", type=float, nargs="+", default=[1.0, 2.5, 5.0], help="seconds")
    parser.add_argument("--every", type=int, default=40, help="steps between probed states of the episode")
    parser.add_argument("--delta", type=float, default=0.05)
    parser.add_argument("--out", type=Path, default=None, help="CSV of the rows")
    args = parser.parse_args()
    spec = select_cells(SweepSpec.from_file(args.sweep), [f"algorithm={args.algorithm}", f"seed={args.seed}"])
    cell = spec.cells[0]
    output = Path("results") / "advantage_slope"
    model, callbacks, _ = build_cell(cell, spec, output)
    probe = SlopeProbe(cell.task, cell.h, args.checkpoints, args.horizons, args.every, args.delta)
    model.learn(args.steps, callback=[probe, *callbacks])
    table = pd.DataFrame(probe.rows)
    table.insert(0, "algorithm", args.algorithm)
    if args.out:
        table.to_csv(args.out, index=False)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))


if __name__ == "__main__":
    main()

"""
Train CT-DDPG on Pendulum and show whether its actor saturates: the logged diagnostics over training,
then the final policy's return from fixed starting angles.

    python benchmarks/probes/saturation_diagnostics.py --seed 4 --sigma 1.0 --kwargs pre_tanh_penalty:0.0

Diagnostics (``train/...``): ``actions_at_bound`` (share of ``|mu(x)| > 0.99`` in the scaled action
space), ``pre_tanh_abs_mean`` (mean ``|u|`` before the tanh) and ``inward_slope_at_bound`` (among
the saturated actions, the share whose critic slope points back into the box). Settings are the
``sweeps/robustness.yml`` cells' at ``h = 0.05``.
"""

from __future__ import annotations

import argparse
import tempfile

import gymnasium as gym
import numpy as np
import pandas as pd
import torch as th
import yaml
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import sb3_ct  # noqa: F401  (registers the envs)
from sb3_ct import CTDDPG

COLUMNS = {
    "time/total_timesteps": "env steps",
    "rollout/ep_integral_return_mean": "integral return",
    "train/actions_at_bound": "actions at bound",
    "train/pre_tanh_abs_mean": "|pre-tanh|",
    "train/inward_slope_at_bound": "inward slope at bound",
}


def returns_from_angles(model: CTDDPG, env_kwargs: dict, angles: np.ndarray, repeats: int = 4) -> pd.DataFrame:
    """Integral return of the deterministic policy from ``theta_0`` at rest, and the share of steps at the bound."""
    rows = []
    env = gym.make("sb3_ct/Pendulum-v1", **env_kwargs)
    pendulum = env.unwrapped
    for angle in angles:
        totals, at_bound = [], []
        for repeat in range(repeats):
            obs, _ = env.reset(seed=repeat)
            pendulum.state = np.array([angle, 0.0])  # type: ignore[attr-defined]
            obs = np.concatenate([pendulum._get_obs(), obs[3:]]).astype(np.float32)  # type: ignore[attr-defined]
            total, step, done = 0.0, 0, False
            while not done:
                action, _ = model.predict(obs, deterministic=True)
                at_bound.append(abs(action[0]) > 0.99 * pendulum.max_torque)  # type: ignore[attr-defined]
                obs, reward, terminated, truncated, _ = env.step(action)
                assert model.dt is not None  # set from the env at construction
                total += np.exp(-model.discount_rate * step * model.dt) * reward * model.dt
                step += 1
                done = terminated or truncated
            totals.append(total)
        rows.append(dict(theta_0=angle, integral_return=np.mean(totals), share_at_bound=np.mean(at_bound)))
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sigma", type=float, default=0.0, help="brownian force noise level")
    parser.add_argument("--timesteps", type=int, default=64_000, help="400 physical seconds per env at h = 0.05")
    parser.add_argument("--kwargs", nargs="*", default=[], metavar="KEY:VALUE", help="CTDDPG keyword arguments")
    args = parser.parse_args()
    th.set_num_threads(1)
    extra = {key: yaml.safe_load(value) for key, value in (item.split(":", 1) for item in args.kwargs)}
    env_kwargs = dict(sigma=args.sigma, noise_scaling="brownian")
    env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=8, seed=args.seed, env_kwargs=env_kwargs)
    model = CTDDPG(
        "MlpPolicy",
        env,
        learning_rate=3e-3,
        learning_starts=2000,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=args.seed,
        **extra,
    )
    with tempfile.TemporaryDirectory() as folder:
        model.set_logger(configure(folder, ["csv"]))
        model.learn(args.timesteps, log_interval=8)
        progress = pd.read_csv(f"{folder}/progress.csv")
    table = progress[[column for column in COLUMNS if column in progress]].rename(columns=COLUMNS)
    print(table.iloc[::4].round(3).to_string(index=False))
    print()
    print(returns_from_angles(model, env_kwargs, np.linspace(-np.pi, np.pi, 9)).round(2).to_string(index=False))


if __name__ == "__main__":
    main()

"""
How well a trained critic knows its own policy: along deterministic episodes of the policy, the critic's value of each
state against the discounted return that followed it, and the critic's advantage over actions at those states.

    python benchmarks/probes/critic_fit.py results/native_ladder/runs/*/model.zip --env sb3_ct/HalfCheetah-v5

For CT-DDPG and DAU the value is ``V(x~)`` and the advantage rate ``qbar(x~, a) - qbar(x~, mu(x~))``; for SB3's DDPG
and TD3 the value is ``h Q(x~, mu(x~))`` and the advantage rate ``Q(x~, a) - Q(x~, mu(x~))`` (their ``Q`` sums rates
without ``h``), in the same units. Printed per model: the correlation and the mean absolute error of the value
against the return-to-go ``sum_{s >= t} exp(-beta (s - t)) r_s h`` (episodes cut at ``T``, as the values are), the
return-to-go's standard deviation, and at each state the standard deviation over 16 uniform actions of the
advantage rate and the norm of its gradient in the action at the policy's action.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import torch as th

import sb3_ct  # noqa: F401  (registers the envs)
from sb3_ct.common.off_policy import ContinuousTimeAlgorithm
from sb3_ct.zoo.registration import ALGORITHMS


def load(path: Path):
    """The model saved at ``path``, by whichever of the package's or SB3's algorithms saved it."""
    import stable_baselines3

    candidates: list[Any] = [*ALGORITHMS.values(), stable_baselines3.TD3, stable_baselines3.DDPG]
    for algorithm in candidates:
        try:
            if issubclass(algorithm, ContinuousTimeAlgorithm):
                return algorithm.load(path, buffer_size=1)
            return algorithm.load(path)
        except (ValueError, KeyError, TypeError):
            continue
    raise SystemExit(f"{path}: not a model of CT-DDPG, DAU, CT-SPG, TD3 or DDPG")


def critic_functions(model: Any, h: float) -> tuple[Callable, Callable]:
    """``(value(obs), advantage_rate(obs, actions))`` in the package's units (per second, rewards times ``h``)."""
    critic: Any = model.critic
    actor: Any = model.actor
    if isinstance(model, ContinuousTimeAlgorithm):
        return critic.value, lambda obs, actions: critic.advantage_rate(obs, actions) - critic.advantage_rate(obs, actor(obs))
    return (
        lambda obs: h * critic.q1_forward(obs, actor(obs)).squeeze(-1),
        lambda obs, actions: (critic.q1_forward(obs, actions) - critic.q1_forward(obs, actor(obs))).squeeze(-1),
    )


def measure(path: Path, env_id: str, episodes: int, discount_rate: float, seed: int) -> dict[str, Any]:
    model = load(path)
    env = gym.make(env_id)
    h = float(env.unwrapped.dt)  # type: ignore[attr-defined]
    value, advantage = critic_functions(model, h)
    states, rewards, returns_to_go = [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        episode_states, episode_rewards, done = [], [], False
        while not done:
            episode_states.append(obs)
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            episode_rewards.append(float(reward) * h)
            done = terminated or truncated
        discount = np.exp(-discount_rate * h)
        to_go, running = np.zeros(len(episode_rewards)), 0.0
        for index in range(len(episode_rewards) - 1, -1, -1):
            running = episode_rewards[index] + discount * running
            to_go[index] = running
        states += episode_states
        rewards += episode_rewards
        returns_to_go.append(to_go)
    obs = th.as_tensor(np.array(states), dtype=th.float32)
    target = np.concatenate(returns_to_go)
    n_actions = int(model.action_space.shape[0])
    with th.no_grad():
        values = value(obs).numpy()
        scaled = th.rand(16, len(obs), n_actions) * 2 - 1  # the policies' actions are scaled to [-1, 1]
        spreads = th.stack([advantage(obs, a) for a in scaled]).std(dim=0).numpy()
    policy_actions = model.actor(obs).detach().requires_grad_(True)
    advantage(obs, policy_actions).sum().backward()
    slope = policy_actions.grad.norm(dim=1).numpy()  # type: ignore[union-attr]
    return dict(
        model=str(path.parent.name),
        return_per_episode=float(np.sum(rewards) / episodes),
        value_correlation=float(np.corrcoef(values, target)[0, 1]),
        value_error=float(np.mean(np.abs(values - target))),
        return_to_go_std=float(np.std(target)),
        advantage_spread=float(np.mean(spreads)),
        advantage_slope=float(np.mean(slope)),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("models", type=Path, nargs="+")
    parser.add_argument("--env", required=True)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--discount-rate", type=float, default=0.8)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--output", type=Path, default=None, help="a CSV of the rows")
    args = parser.parse_args()
    th.set_num_threads(1)
    table = pd.DataFrame([measure(path, args.env, args.episodes, args.discount_rate, args.seed) for path in args.models])
    print(table.to_string(index=False, float_format=lambda value: f"{value:.3f}"))
    if args.output is not None:
        table.to_csv(args.output, index=False)


if __name__ == "__main__":
    main()

"""
CT-DDPG with another critic, rungs of the native-``h`` ladder (docs/experiment-log.md), each a change of the built
model of a sweep file's CT-DDPG cell:

- ``one_network``: DDPG's critic, one network ``Q(x~, a)`` in place of the value and advantage-rate networks. With
  ``V(x~) = Q(x~, mu(x~))`` and ``qbar(x~, a) = Q(x~, a) / h`` the martingale residual of a one-step window is DDPG's
  TD error, ``Q(x, a) - r h - exp(-beta h) Q'(x', mu'(x'))``, and its semi-gradient is DDPG's; the target value
  ``Q'(x~, mu'(x~))`` has DDPG's target actor and target ``Q`` (Polyak rate ``tau``).
- ``one_network_ddpg_scale``: the same network in DDPG's units, ``Q = h Q_net``: the network's output is
  ``Q / h``, as SB3's DDPG critic's (rewards not times ``h``); the loss is DDPG's times ``h^2``, which Adam ignores.
- ``value_ddpg_scale``: CT-DDPG's own two networks, the value's output in those units, ``V = h V_net``.

Everything else is the cell's CT-DDPG: windows, warm-up, pre-tanh penalty, terminal loss, exploration.

    python benchmarks/probes/critic_variants.py sweeps/mujoco_learning_rate.yml --variant one_network --h 0.05 \
        --sigma 0 --seed 0 --output results/native_ladder

Writes the cell as ``ctddpg_<variant>`` to ``<output>/cells/`` (the settings key of the file's CT-DDPG cell,
``+<variant>``), beside the ladder sweep's cells.
"""

from __future__ import annotations

import argparse
import copy
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch as th
import yaml
from stable_baselines3.common.policies import ContinuousCritic
from torch import nn

import sb3_ct  # noqa: F401  (registers the envs)
from sb3_ct.common.policies import make_optimizer
from sb3_ct.ctddpg import CTDDPG
from sb3_ct.ctddpg.policies import AdvantageValueCritic
from sb3_ct.experiments.sweep import VARIANTS, SweepSpec, run_cell, select_cells


class OneNetworkAdvantage(nn.Module):
    """``qbar(x~, a) = Q(x~, a) / h = Q_net(x~, a) scale / h``."""

    def __init__(self, q_network: ContinuousCritic, step_size: float, scale: float = 1.0):
        super().__init__()
        self.q_network, self.step_size, self.scale = q_network, step_size, scale

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.q_network.q1_forward(obs, actions) * (self.scale / self.step_size)

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


class OneNetworkValue(nn.Module):
    """``V(x~) = Q(x~, mu(x~)) = Q_net(x~, mu(x~)) scale``, the action detached (the actor learns from its own loss only)."""

    def __init__(self, q_network: ContinuousCritic, actor: nn.Module, scale: float = 1.0):
        super().__init__()
        self.q_network, self.actor, self.scale = q_network, actor, scale

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.q_network.q1_forward(obs, self.actor(obs).detach()).squeeze(-1) * self.scale

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


class ScaledValue(nn.Module):
    """``V(x~) = scale V_net(x~)``."""

    def __init__(self, value_network: nn.Module, scale: float):
        super().__init__()
        self.value_network, self.scale = value_network, scale

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.value_network(obs) * self.scale

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


def one_network_critic(model: CTDDPG, scale: float = 1.0) -> None:
    """Replace the model's value and advantage-rate networks by one ``Q`` network (a fresh one, of the ``qf`` sizes)."""
    assert model.dt is not None
    policy = model.policy
    q_network = policy.make_advantage()
    advantage = OneNetworkAdvantage(q_network, model.dt, scale)
    critic = AdvantageValueCritic(advantage, OneNetworkValue(q_network, policy.actor, scale))  # type: ignore[arg-type]
    rate = model.lr_schedule(1)
    critic.optimizer = make_optimizer(policy.optimizer_class, q_network.parameters(), rate, policy.optimizer_kwargs)
    target = copy.deepcopy(critic.value)  # Q' and mu', Polyak-averaged together by the value target's update
    target.set_training_mode(False)
    target.requires_grad_(False)
    policy.critic, policy.value_target = critic, target
    model.critic, model.value_target = critic, target


def value_in_ddpg_units(model: CTDDPG) -> None:
    """``V = h V_net`` for the value network and its target (the same parameters, which the optimizer keeps)."""
    assert model.dt is not None
    policy = model.policy
    policy.critic.value = ScaledValue(policy.critic.value, model.dt)  # type: ignore[assignment]
    policy.value_target = model.value_target = ScaledValue(policy.value_target, model.dt)  # type: ignore[assignment]


VARIANTS_OF_THE_CRITIC = {
    "one_network": one_network_critic,
    "one_network_ddpg_scale": lambda model: one_network_critic(model, scale=model.dt),
    "value_ddpg_scale": value_in_ddpg_units,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("spec", type=Path, help="the sweep file whose ctddpg cell is run")
    parser.add_argument("--variant", choices=sorted(VARIANTS_OF_THE_CRITIC), required=True)
    parser.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="hyperparameters over the cell's (YAML values), e.g. window_time=null window_length=1; the cell's name "
        "then ends with --name",
    )
    parser.add_argument("--name", default=None, help="the cell's algorithm name (default: ctddpg_<variant>)")
    parser.add_argument("--h", type=float, required=True)
    parser.add_argument("--sigma", type=float, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("results/native_ladder"))
    args = parser.parse_args()
    algorithm = "ctddpg"
    spec = select_cells(
        SweepSpec.from_file(args.spec), [f"algorithm={algorithm}", f"h={args.h}", f"sigma={args.sigma}", f"seed={args.seed}"]
    )
    if len(spec.cells) != 1:
        where = f"h={args.h}, sigma={args.sigma}, seed={args.seed}"
        raise SystemExit(f"{args.spec} has {len(spec.cells)} {algorithm} cells at {where}")
    name = args.name or f"{algorithm}_{args.variant}"
    VARIANTS[name] = (algorithm, lambda spec, h: {})
    changed = {key: yaml.safe_load(value) for key, value in (item.split("=", 1) for item in args.set)}
    spec = replace(
        spec,
        cells=(replace(spec.cells[0], algorithm=name),),
        hyperparams={**spec.hyperparams, name: {**spec.hyperparams.get(algorithm, {}), **changed}},
    )

    def change(model: Any) -> str:
        VARIANTS_OF_THE_CRITIC[args.variant](model)
        return args.variant

    print(run_cell(spec.cells[0], spec, args.output, change_model=change))  # type: ignore[arg-type]


if __name__ == "__main__":
    main()

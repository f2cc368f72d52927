"""
CT-DDPG with DDPG's critic: one network ``Q(x~, a)`` in place of the value and advantage-rate networks, a rung of the
native-``h`` ladder (docs/experiment-log.md). With ``V(x~) = Q(x~, mu(x~))`` and ``qbar(x~, a) = Q(x~, a) / h``
the martingale residual of a one-step window is DDPG's TD error, ``Q(x, a) - r h - exp(-beta h) Q'(x', mu'(x'))``,
and its semi-gradient is DDPG's; the target value ``Q'(x~, mu'(x~))`` has DDPG's target actor and target ``Q``
(Polyak rate ``tau``). Everything else is the cell's CT-DDPG: windows, warm-up, pre-tanh penalty, terminal loss,
exploration, rewards times ``h``.

    python benchmarks/probes/one_network_critic.py sweeps/mujoco_learning_rate.yml --h 0.05 --sigma 0 --seed 0 \
        --output results/native_ladder

Writes the cell as ``ctddpg_one_network`` to ``<output>/cells/`` (the settings key of the file's CT-DDPG cell,
``+one_network``), beside the ladder sweep's cells.
"""

from __future__ import annotations

import argparse
import copy
from dataclasses import replace
from pathlib import Path

import torch as th
from stable_baselines3.common.policies import ContinuousCritic
from torch import nn

import sb3_ct  # noqa: F401  (registers the envs)
from sb3_ct.common.policies import make_optimizer
from sb3_ct.ctddpg import CTDDPG
from sb3_ct.ctddpg.policies import AdvantageValueCritic
from sb3_ct.experiments.sweep import VARIANTS, SweepSpec, run_cell, select_cells

NAME = "ctddpg_one_network"


class OneNetworkAdvantage(nn.Module):
    """``qbar(x~, a) = Q(x~, a) / h``."""

    def __init__(self, q_network: ContinuousCritic, step_size: float):
        super().__init__()
        self.q_network, self.step_size = q_network, step_size

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.q_network.q1_forward(obs, actions) / self.step_size

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


class OneNetworkValue(nn.Module):
    """``V(x~) = Q(x~, mu(x~))``, the action detached (the actor learns from its own loss only)."""

    def __init__(self, q_network: ContinuousCritic, actor: nn.Module):
        super().__init__()
        self.q_network, self.actor = q_network, actor

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.q_network.q1_forward(obs, self.actor(obs).detach()).squeeze(-1)

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


def one_network_critic(model: CTDDPG) -> str:
    """Replace the model's value and advantage-rate networks by one ``Q`` network (a fresh one, of the ``qf`` sizes)."""
    assert model.dt is not None
    policy = model.policy
    q_network = policy.make_advantage()
    critic = AdvantageValueCritic(OneNetworkAdvantage(q_network, model.dt), OneNetworkValue(q_network, policy.actor))  # type: ignore[arg-type]
    rate = model.lr_schedule(1)
    critic.optimizer = make_optimizer(policy.optimizer_class, q_network.parameters(), rate, policy.optimizer_kwargs)
    target = copy.deepcopy(critic.value)  # Q' and mu', Polyak-averaged together by the value target's update
    target.set_training_mode(False)
    target.requires_grad_(False)
    policy.critic, policy.value_target = critic, target
    model.critic, model.value_target = critic, target
    return "one_network"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("spec", type=Path, help="the sweep file whose ctddpg cell is run")
    parser.add_argument("--h", type=float, required=True)
    parser.add_argument("--sigma", type=float, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("results/native_ladder"))
    args = parser.parse_args()
    spec = select_cells(
        SweepSpec.from_file(args.spec), ["algorithm=ctddpg", f"h={args.h}", f"sigma={args.sigma}", f"seed={args.seed}"]
    )
    if len(spec.cells) != 1:
        raise SystemExit(f"{args.spec} has {len(spec.cells)} ctddpg cells at h={args.h}, sigma={args.sigma}, seed={args.seed}")
    VARIANTS[NAME] = ("ctddpg", lambda spec, h: {})
    spec = replace(
        spec,
        cells=(replace(spec.cells[0], algorithm=NAME),),
        hyperparams={**spec.hyperparams, NAME: spec.hyperparams.get("ctddpg", {})},
    )
    print(run_cell(spec.cells[0], spec, args.output, change_model=one_network_critic))  # type: ignore[arg-type]


if __name__ == "__main__":
    main()

"""sb3_ct.experimental.NaturalAdam: Adam's step where the second moment is a scalar, Fisher scoring's rate along
a direction of small curvature, its state saved with the model."""

import copy

import pytest
import torch as th

from sb3_ct.common import optimizers
from sb3_ct.common.optimizers import fused_adam_supported
from sb3_ct.common.policies import make_optimizer
from sb3_ct.ctddpg.lq_policies import LinearQuadraticPolicy
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AWARE
from sb3_ct.experimental import NaturalAdam, ResidualWeightedCTDDPG


def trajectories(
    size: int, steps: int = 200, fused: bool = True, **kwargs
) -> tuple[th.Tensor, th.Tensor, list[tuple[th.Tensor, th.Tensor]]]:
    """The same noisy gradients fed to NaturalAdam and to torch's Adam from the same start (and every iterate)."""
    generator = th.Generator().manual_seed(0)
    start = th.randn(size, generator=generator)
    natural, adam = th.nn.Parameter(start.clone()), th.nn.Parameter(start.clone())
    optimizers = [NaturalAdam([natural], lr=1e-2, fused=fused, **kwargs), th.optim.Adam([adam], lr=1e-2, fused=fused)]
    iterates = []
    for _ in range(steps):
        gradient = natural.detach() + th.randn(size, generator=generator)
        natural.grad, adam.grad = gradient.clone(), gradient.clone()
        for optimizer in optimizers:
            optimizer.step()
        iterates.append((natural.detach().clone(), adam.detach().clone()))
    return natural.detach(), adam.detach(), iterates


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("size, kwargs", [(1, {}), (50, dict(max_dense_parameters=49))])
def test_one_parameter_and_a_large_group_step_as_adam_to_the_bit(size, kwargs, fused):
    # one parameter has no direction to precondition; a group above max_dense_parameters takes Adam's update: both
    # run torch's own, so a policy's networks of many parameters train exactly as with Adam
    natural, adam, _ = trajectories(size, fused=fused, **kwargs)
    assert th.equal(natural, adam)


def test_fused_adam_only_where_torch_lists_the_device(monkeypatch):
    # torch checks a fused optimizer's device only at its first step: a device without the kernel (here the CPU,
    # struck off torch's list) must get the unfused update from the policies' make_optimizer and from NaturalAdam
    net = th.nn.Linear(3, 1)
    assert fused_adam_supported(net.parameters())
    assert not fused_adam_supported([th.zeros(2, dtype=th.int64)])
    monkeypatch.setattr(optimizers, "_get_fused_kernels_supported_devices", lambda: ["cuda"])
    assert not fused_adam_supported(net.parameters())
    adam = make_optimizer(th.optim.Adam, net.parameters(), 1e-2, {})
    natural = NaturalAdam(net.parameters(), lr=1e-2, adam_steps=1)
    (net(th.randn(8, 3)) ** 2).mean().backward()
    adam.step()
    natural.step()
    assert not adam.defaults["fused"] and natural.param_groups[0]["fused"] is False
    monkeypatch.undo()
    # nor where the user's options exclude it: torch refuses a fused differentiable Adam
    differentiable = make_optimizer(th.optim.Adam, net.parameters(), 1e-2, dict(differentiable=True))
    assert differentiable.defaults["differentiable"] and not differentiable.defaults["fused"]


def test_a_dense_group_does_not_step_as_adam():
    # the mutation check of the test above: with several parameters the full matrix changes the step
    natural, adam, _ = trajectories(4)
    assert not th.allclose(natural, adam, atol=1e-3)


def test_adam_steps_are_adams_and_then_the_full_matrix_starts_afresh():
    _, _, iterates = trajectories(4, steps=150, adam_steps=100)
    assert all(th.equal(natural, adam) for natural, adam in iterates[:100])
    assert not th.allclose(*iterates[-1], atol=1e-3)
    # afresh: the 101st step is that of a new NaturalAdam from the 100th iterate with the same gradient, not one
    # carrying Adam's moments
    generator = th.Generator().manual_seed(0)
    start = th.randn(4, generator=generator)
    gradients = []
    parameter = th.nn.Parameter(start.clone())
    switching = NaturalAdam([parameter], lr=1e-2, adam_steps=100)
    for _ in range(101):
        gradients.append(parameter.detach() + th.randn(4, generator=generator))
        parameter.grad = gradients[-1].clone()
        switching.step()
    fresh = th.nn.Parameter(iterates[99][0].clone())
    fresh.grad = gradients[-1].clone()
    NaturalAdam([fresh], lr=1e-2).step()
    assert th.equal(parameter.detach(), fresh.detach())
    assert "dense_step" in switching.state[parameter] and "exp_avg_sq" in switching.state[parameter]


def flat_direction_error(optimizer_class: type[th.optim.Optimizer], seed: int, steps: int = 500) -> float:
    """
    Noisy least squares with two features of correlation 0.99, started 1 off the optimum along the flat direction
    (the covariance's small eigenvector), the rate decayed from 1e-2 to 1e-4: the distance left along it.
    """
    generator = th.Generator().manual_seed(seed)
    covariance = th.tensor([[1.0, 0.99], [0.99, 1.0]])
    cholesky = th.linalg.cholesky(covariance)
    optimum = th.tensor([1.0, -1.0])
    flat = th.linalg.eigh(covariance).eigenvectors[:, 0]
    theta = th.nn.Parameter(optimum + flat)
    optimizer = optimizer_class([theta], lr=1e-2)
    for step in range(steps):
        for group in optimizer.param_groups:
            group["lr"] = 1e-2 + (1e-4 - 1e-2) * step / steps
        features = th.randn(64, 2, generator=generator) @ cholesky.T
        targets = features @ optimum + 0.3 * th.randn(64, generator=generator)
        loss = 0.5 * ((features @ theta - targets) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return float((theta.detach() - optimum) @ flat)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_direction_of_small_curvature_relaxes_at_the_rate_of_the_others(seed):
    # Adam moves along the flat direction in proportion to sqrt of its curvature (0.01 here): about half of the
    # displacement is left after 500 steps; the inverse of the full matrix brings it to the noise's level
    assert abs(flat_direction_error(th.optim.Adam, seed)) > 0.4
    assert abs(flat_direction_error(NaturalAdam, seed)) < 0.15


def test_zero_gradients_leave_the_parameters_where_they_are():
    # as Adam does (m / (sqrt(v) + eps) = 0); the full matrix's inverse would make it 0 / 0
    parameter = th.nn.Parameter(th.ones(3))
    optimizer = NaturalAdam([parameter], lr=1e-2)
    for _ in range(3):
        parameter.grad = th.zeros(3)
        optimizer.step()
    assert th.equal(parameter.detach(), th.ones(3))


@pytest.mark.parametrize("adam_steps", [0, 3, 10])  # the full matrix's state, switched, still Adam's at the save
def test_its_state_round_trips_through_state_dict(adam_steps):
    parameters = [th.nn.Parameter(th.zeros(2)), th.nn.Parameter(th.zeros(3))]
    optimizer = NaturalAdam(parameters, lr=1e-2, adam_steps=adam_steps)
    for step in range(5):
        for parameter in parameters:
            parameter.grad = th.full_like(parameter, float(step + 1)) + th.arange(parameter.numel())
        optimizer.step()
    clones = [th.nn.Parameter(parameter.detach().clone()) for parameter in parameters]
    restored = NaturalAdam(clones, lr=1e-2, adam_steps=adam_steps)
    # a copy, as a saved file gives: torch's load_state_dict keeps the given tensors, which the first optimizer's
    # next step would then update in place for both
    restored.load_state_dict(copy.deepcopy(optimizer.state_dict()))
    for parameter, clone in zip(parameters, clones, strict=True):
        parameter.grad = th.ones_like(parameter)
        clone.grad = th.ones_like(clone)
    optimizer.step()
    restored.step()
    for parameter, clone in zip(parameters, clones, strict=True):
        assert th.equal(parameter, clone)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(lr=0.0), "learning rate"),
        (dict(betas=(0.9, 1.0)), "betas"),
        (dict(max_dense_parameters=0), "max_dense"),
        (dict(damping=0.0), "damping"),
        (dict(adam_steps=-1), "adam_steps"),
        (dict(adam_steps=1.5), "adam_steps"),
    ],
)
def test_bad_arguments_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NaturalAdam([th.nn.Parameter(th.zeros(1))], **kwargs)


def test_ctddpg_takes_it_as_the_policy_optimizer_and_saves_it(tmp_path):
    env = LQVecEnv(num_envs=2, h=1e-2, seed=0, action_bound=5.0, **MODEL_AWARE)
    model = ResidualWeightedCTDDPG(
        LinearQuadraticPolicy,
        env,
        window_length=1,
        advantage_gradient="window_start",
        learning_starts=50,
        policy_kwargs=dict(target=MODEL_AWARE["w"], optimizer_class=NaturalAdam),
        seed=0,
    )
    model.learn(200)
    # the critic's 6 parameters get the full matrix; the residual-variance MLP, above 64, Adam's diagonal step
    critic_state = model.critic.optimizer.state_dict()["state"]
    assert critic_state[0]["exp_avg_sq"].shape == (6, 6)
    assert model.residual_variance is not None
    variance_state = model.residual_variance.optimizer.state_dict()["state"]
    assert all(state["exp_avg_sq"].ndim <= 2 and state["exp_avg_sq"].shape != (6, 6) for state in variance_state.values())
    model.save(tmp_path / "model")
    loaded = ResidualWeightedCTDDPG.load(tmp_path / "model", env=env)
    assert isinstance(loaded.critic.optimizer, NaturalAdam)
    assert th.equal(loaded.critic.optimizer.state_dict()["state"][0]["exp_avg_sq"], critic_state[0]["exp_avg_sq"])

"""The advantage rate that is a concave quadratic in the action (``policy_kwargs=dict(advantage_form="quadratic")``)."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

from sb3_ct import CTDDPG, DAU
from sb3_ct.ctddpg.policies import QuadraticActionAdvantage


def make_advantage(obs_dim: int, action_dim: int, seed: int) -> QuadraticActionAdvantage:
    th.manual_seed(seed)
    observation_space = spaces.Box(-1.0, 1.0, (obs_dim,))
    action_space = spaces.Box(-1.0, 1.0, (action_dim,))
    return QuadraticActionAdvantage(
        observation_space, action_space, [16], FlattenExtractor(observation_space), obs_dim, activation_fn=nn.SiLU
    )


@settings(max_examples=20, deadline=None)
@given(action_dim=st.integers(1, 3), seed=st.integers(0, 10_000))
def test_it_is_a_concave_quadratic_in_the_action(action_dim, seed):
    advantage = make_advantage(3, action_dim, seed)
    state = 3 * th.randn(1, 3)

    def rate(action: th.Tensor) -> th.Tensor:
        return advantage.q1_forward(state, action.unsqueeze(0)).sum()

    first, second = th.randn(action_dim), 5 * th.randn(action_dim)
    hessian = th.autograd.functional.hessian(rate, first)
    # the same curvature at any action (a quadratic), negative definite (concave)
    th.testing.assert_close(th.autograd.functional.hessian(rate, second), hessian, rtol=1e-4, atol=1e-6)
    assert th.linalg.eigvalsh(hessian).max() < 0
    # and the second-order Taylor expansion is exact
    gradient = th.autograd.functional.jacobian(rate, first)
    step = second - first
    expected = rate(first) + gradient @ step + 0.5 * step @ hessian @ step
    th.testing.assert_close(rate(second), expected, rtol=1e-4, atol=1e-4)


def test_it_fits_a_state_dependent_quadratic_that_an_lq_advantage_has():
    # q(x, a) = 2 x a - 0.5 (1 + x^2) a^2 + a state-only term, which the re-centring removes: the form fits it to
    # within a few per cent of the spread of q over the data (an unconstrained curvature would fit it too: this checks
    # that the parametrization reaches a state-dependent slope and curvature, not that it beats an MLP)
    advantage = make_advantage(1, 1, seed=0)
    optimizer = th.optim.Adam(advantage.parameters(), lr=1e-2)
    generator = th.Generator().manual_seed(0)

    def target(states: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return (2 * states * actions - 0.5 * (1 + states**2) * actions**2).squeeze(-1)

    for _ in range(1500):
        states, actions = 2 * th.rand(256, 1, generator=generator) - 1, 2 * th.rand(256, 1, generator=generator) - 1
        zeros = th.zeros_like(actions)
        fitted = advantage.q1_forward(states, actions) - advantage.q1_forward(states, zeros)
        loss = ((fitted.squeeze(-1) - target(states, actions)) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    states, actions = 2 * th.rand(2048, 1, generator=generator) - 1, 2 * th.rand(2048, 1, generator=generator) - 1
    with th.no_grad():
        fitted = (advantage.q1_forward(states, actions) - advantage.q1_forward(states, th.zeros_like(actions))).squeeze(-1)
    truth = target(states, actions)
    assert (fitted - truth).abs().max() < 0.05 * truth.std()


@pytest.mark.parametrize("algorithm", [CTDDPG, DAU])
def test_quadratic_advantage_trains_and_survives_save_load(algorithm, tmp_path, tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=2, env_kwargs=dict(h=0.05))
    kwargs = dict(tiny_kwargs, policy_kwargs=dict(net_arch=[16, 16], advantage_form="quadratic"))
    model = algorithm("MlpPolicy", env, **kwargs)
    assert isinstance(model.critic.advantage, QuadraticActionAdvantage)
    start = th.nn.utils.parameters_to_vector(model.critic.advantage.parameters()).detach().clone()
    model.learn(300)
    assert not th.equal(th.nn.utils.parameters_to_vector(model.critic.advantage.parameters()), start)
    model.save(tmp_path / "model")
    loaded = algorithm.load(tmp_path / "model", env=env)
    assert isinstance(loaded.critic.advantage, QuadraticActionAdvantage)
    observations = np.stack([env.observation_space.sample() for _ in range(10)])
    expected, _ = model.predict(observations, deterministic=True)
    np.testing.assert_array_equal(loaded.predict(observations, deterministic=True)[0], expected)
    obs = th.as_tensor(observations)
    actions = th.rand(10, 1) * 2 - 1
    with th.no_grad():
        th.testing.assert_close(loaded.critic.advantage_rate(obs, actions), model.critic.advantage_rate(obs, actions))


def test_an_unknown_advantage_form_names_the_choices(tiny_kwargs):
    with pytest.raises(ValueError, match="'mlp', 'quadratic'"):
        CTDDPG("MlpPolicy", "sb3_ct/ModelAgnosticLQ-v0", **dict(tiny_kwargs, policy_kwargs=dict(advantage_form="cubic")))

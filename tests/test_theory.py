"""
Theorems 4.2 and 4.3 with fixed networks on the model-aware LQ problem (loose bounds).

One-step (L = 1) semi-gradient, scaled by 1/h as in eq. (4.4): its variance grows like 1/h, so
h Var stays of order one. Windowed semi-gradient with L h = delta held fixed: its variance stays
bounded as h shrinks.
"""

import numpy as np
import pytest
import torch as th

from sb3_ct import CTDDPG
from sb3_ct.common.callbacks import GradientNoiseRatioCallback, noise_to_signal_ratio, value_gradient_samples
from sb3_ct.common.martingale import (
    first_step_martingale_targets,
    restrict_advantage_gradient,
    windowed_martingale_target,
)
from sb3_ct.ctddpg.lq_policies import LinearQuadraticPolicy
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AWARE, LQProblem

DELTA = 0.1  # window duration L h


def fixed_model(h: float, window_length: int) -> CTDDPG:
    """A CTDDPG with fixed linear-quadratic networks and a buffer of 64 full episodes of random actions."""
    steps = round(1.0 / h)  # T = 1
    env = LQVecEnv(num_envs=64, h=h, seed=0, **MODEL_AWARE)
    model = CTDDPG(
        LinearQuadraticPolicy,
        env,
        window_length=window_length,
        learning_starts=10**9,  # no training: uniform random actions fill the buffer
        discount_rate=0.0,
        buffer_size=64 * steps,
        policy_kwargs=dict(target=1.0, gain_init=2.0),
        seed=0,
    )
    model.learn(64 * steps)
    with th.no_grad():
        for value in (model.critic.value, model.value_target):
            value.theta.copy_(th.tensor([0.1, -0.2, 0.0]))
        model.critic.advantage.gain.fill_(2.5)
        model.critic.advantage.log_scale.copy_(th.tensor([-3.2, 0.0]))
    return model


def gradient_variance(h: float, window_length: int, scale_by_inverse_h: bool) -> float:
    th.manual_seed(0)
    gradients = value_gradient_samples(fixed_model(h, window_length), 2000, 1, scale_by_inverse_h=scale_by_inverse_h)
    return float(((gradients - gradients.mean(dim=0)) ** 2).sum(dim=1).mean())


def test_one_step_variance_blows_up_and_windowed_variance_stays_bounded():
    coarse, fine = 3e-3, 1e-3
    one_step = {h: gradient_variance(h, 1, scale_by_inverse_h=True) for h in (coarse, fine)}
    windowed = {h: gradient_variance(h, round(DELTA / h), scale_by_inverse_h=False) for h in (coarse, fine)}
    # Theorem 4.2: Var grows like 1/h (here h shrinks 3.3x), h Var stays of order one
    assert one_step[fine] / one_step[coarse] > 2.0
    assert 0.5 < (fine * one_step[fine]) / (coarse * one_step[coarse]) < 2.0
    # Theorem 4.3: with L h fixed the variance does not blow up (seen: ratio 1.1)
    assert windowed[fine] / windowed[coarse] < 1.6


def test_nsr_helpers_and_callback():
    samples = th.tensor([[1.0, 0.0], [3.0, 0.0]])  # mean (2, 0), variance 1
    assert noise_to_signal_ratio(samples) == pytest.approx(0.25)
    env = LQVecEnv(num_envs=4, h=0.05, seed=0, **MODEL_AWARE)
    model = CTDDPG("MlpPolicy", env, learning_starts=40, batch_size=16, policy_kwargs=dict(net_arch=[8]))
    callback = GradientNoiseRatioCallback(log_freq=20, n_batches=4)
    model.learn(400, callback=callback)
    assert callback.history and all(np.isfinite(nsr) and nsr > 0 for _, nsr, _ in callback.history)
    timesteps = [step for step, _, _ in callback.history]
    assert timesteps == sorted(timesteps) and timesteps[0] > model.learning_starts
    assert callback.moving_average == pytest.approx(callback.history[-1][2])


def test_value_gradient_with_a_fixed_window_and_the_target_synced():
    model = fixed_model(0.01, window_length=(2, 10))
    with th.no_grad():  # a lagged target that differs from the online network
        model.value_target.theta.copy_(th.tensor([0.5, 0.3, 0.1]))
    lagged = model.value_target
    np.random.seed(1)  # the buffer samples with numpy's global generator, as SB3's ...
    th.manual_seed(1)  # ... and the target's later steps are drawn with torch's
    gradients = value_gradient_samples(model, 3, 64, window_length=4, synced_target=True)
    assert model.value_target is lagged and th.equal(lagged.theta, th.tensor([0.5, 0.3, 0.1]))
    # the same windows again, by hand: L = 4 and V_theta (not the lagged target) at the window end
    np.random.seed(1)
    th.manual_seed(1)
    for gradient in gradients:
        _, windows, _ = model.sample_windows_and_terminals(64, 4)
        assert windows.mask.shape[1] == 4
        start = windows.observations[:, 0]
        with th.no_grad():
            rates = model._advantage_rates(windows, model.actor(start))
            target = windowed_martingale_target(
                windows.rewards, rates, windows.mask, model.critic.value(windows.next_observations),
                windows.terminated, windows.terminal_rewards, dt=model.dt, discount_rate=model.discount_rate,
            )  # fmt: skip
        residual = model.critic.value(start) - target
        expected = th.autograd.grad((residual**2).mean() / 2, [model.critic.value.theta])[0]
        th.testing.assert_close(gradient, expected)


@pytest.mark.parametrize("advantage_gradient", ["window_start", "first_step"])
def test_nsr_callback_takes_ctspg_and_every_estimator(advantage_gradient):
    from sb3_ct import CTSPG

    env = LQVecEnv(num_envs=4, h=0.05, seed=0, **MODEL_AWARE)
    for algorithm in (CTSPG, CTDDPG):
        model = algorithm(
            "MlpPolicy", env, learning_starts=40, batch_size=16, window_length=(2, 4),
            advantage_gradient=advantage_gradient, policy_kwargs=dict(net_arch=[8]),
        )  # fmt: skip
        callback = GradientNoiseRatioCallback(log_freq=20, n_batches=4)
        model.learn(200, callback=callback)
        assert callback.history and all(np.isfinite(nsr) and nsr > 0 for _, nsr, _ in callback.history)


def model_aware_windows(n_windows: int, h: float, window_length: int, exploration: float, seed: int):
    """
    Windows of the model-aware SDE ``dX = a (B dt + D dW)`` under ``a = a*(t, x) + exploration * N(0, 1)``,
    with the exact optimal value ``V`` at every state and three features of ``q``: with
    ``u = a - a*``, ``-D^2 k2(t) u^2`` (the true ``q`` is exactly this: ``p = (1, 0, 0)``), ``u`` and the
    curvature term ``u^2 x``. Holding ``a`` over a step makes the Euler step exact.
    """
    rng = np.random.default_rng(seed)
    problem = LQProblem(**MODEL_AWARE, beta=0.0, T=1.0)
    starts = rng.integers(0, round(1.0 / h) - window_length + 1, size=n_windows)
    times = (starts[:, None] + np.arange(window_length + 1)) * h
    states = np.empty((n_windows, window_length + 1))
    actions = np.empty((n_windows, window_length))
    states[:, 0] = rng.uniform(-1.0, 2.0, size=n_windows)
    for step in range(window_length):
        actions[:, step] = problem.optimal_action(times[:, step], states[:, step]) + exploration * rng.standard_normal(
            n_windows
        )
        noise = np.sqrt(h) * rng.standard_normal(n_windows)
        states[:, step + 1] = states[:, step] + actions[:, step] * (problem.B * h + problem.D * noise)
    gap = actions - problem.optimal_action(times[:, :-1], states[:, :-1])
    k2 = problem.riccati(times[:, :-1])[..., 0]
    features = np.stack([-(problem.D**2) * k2 * gap**2, gap, gap**2 * states[:, :-1]], axis=-1)
    return th.tensor(features), th.tensor(problem.value(times, states))


def fixed_point(features: th.Tensor, values: th.Tensor, h: float, advantage_gradient: str) -> np.ndarray:
    """The parameters ``p`` of ``q = features @ p`` where the estimator's gradient vanishes (it is affine in ``p``)."""
    n_windows, window_length, n_features = features.shape
    mask = th.ones(n_windows, window_length, dtype=th.float64)
    zeros = th.zeros(n_windows, dtype=th.float64)
    rewards = th.zeros(n_windows, window_length, dtype=th.float64)

    def gradient(p: th.Tensor) -> th.Tensor:
        p = p.clone().requires_grad_(True)
        q = restrict_advantage_gradient(features @ p, advantage_gradient)
        if advantage_gradient == "first_step":
            # the advantage's share of the package's loss: the first step's target against V at the window start
            targets = first_step_martingale_targets(
                rewards, q, mask, values[:, -1], values[:, 1], zeros, zeros, dt=h, discount_rate=0.0
            )
            loss = ((values[:, 0] - targets[:, 1]) ** 2).mean()
        else:
            target = windowed_martingale_target(rewards, q, mask, values[:, -1], zeros, zeros, dt=h, discount_rate=0.0)
            loss = ((values[:, 0] - target) ** 2).mean()
        return th.autograd.grad(loss, p)[0]

    offset = gradient(th.zeros(n_features, dtype=th.float64))
    basis = th.eye(n_features, dtype=th.float64)
    jacobian = th.stack([gradient(basis[i]) - offset for i in range(n_features)], dim=1)
    return th.linalg.solve(jacobian, -offset).numpy()


def fixed_points_over_data_sets(*advantage_gradients: str) -> list[np.ndarray]:
    """Each estimator's ``(4, 3)`` fixed points on the same 4 data sets of 50k windows (``h = 0.01``, ``L = 10``)."""
    data_sets = [model_aware_windows(50_000, 0.01, window_length=10, exploration=2.0, seed=seed) for seed in range(4)]
    return [np.array([fixed_point(*data, 0.01, estimator) for data in data_sets]) for estimator in advantage_gradients]


def test_first_step_estimator_is_unbiased_and_learns_the_action_slope_with_less_noise():
    # One step's residual in place of the window's: the slope's test function u multiplies one step's noise, not
    # ten. Seen (h = 0.01, L = 10, exploration 2, 6 data sets of 50k windows): slope p1 sd 0.104 (window_start) ->
    # 0.026 (first_step); the curvature p0 sd 0.37 -> 0.55 (window_start also identifies it through the later
    # steps' rates, whose u^2 share the exploration's mean); means 0.98 / 1.26 of the true 1.
    window_start, first_step = fixed_points_over_data_sets("window_start", "first_step")
    assert first_step[:, 1].std() < 0.5 * window_start[:, 1].std()
    assert np.all(np.abs(first_step[:, 1:]) < 0.08)
    # unbiased where the full window's gradient is not (its p0 is 2.1 on these data, the previous test)
    pooled = fixed_point(*model_aware_windows(400_000, 0.01, window_length=10, exploration=2.0, seed=0), 0.01, "first_step")
    assert abs(pooled[0] - 1.0) < 0.6 and np.all(np.abs(pooled[1:]) < 0.05)



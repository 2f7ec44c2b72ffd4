"""BalancingWalk: the controller holds the pole, the push sways it, the draws, seeding, errors."""

import pytest
import torch

from torch_sfa.envs import (
    BALANCE_GAINS,
    BalancingWalk,
    CartPole,
    CartPoleParams,
    Pong,
    RandomWalk,
    collect,
)
from torch_sfa.errors import ArgumentError


def linearised_cartpole(p: CartPoleParams) -> tuple[torch.Tensor, torch.Tensor]:
    """Euler-discretised (A, B) of the cart-pole at the upright pole, state (theta, omega,
    x, v), input the action (force = max_force x action), from the equations of motion of
    `torch_sfa.envs.cartpole.derivatives` with sin theta = theta, cos theta = 1."""
    total, mp, ell = p.cart_mass + p.pole_mass, p.pole_mass, p.pole_half_length
    den = ell * (4.0 / 3.0 * total - mp)
    a = torch.zeros(4, 4, dtype=torch.float64)
    b = torch.zeros(4, 1, dtype=torch.float64)
    a[0, 1] = a[2, 3] = 1.0
    a[1, 0], b[1, 0] = total * p.gravity / den, -p.max_force / den
    a[3, 0], b[3, 0] = -mp * ell * a[1, 0] / total, (p.max_force - mp * ell * b[1, 0]) / total
    return torch.eye(4, dtype=torch.float64) + p.dt * a, p.dt * b


def test_the_gains_are_the_lqr_gains_and_stabilise_the_linearised_pole():
    ad, bd = linearised_cartpole(CartPoleParams())
    q = torch.diag(torch.tensor([1.0, 0.1, 1.0, 0.1], dtype=torch.float64))
    r = torch.ones(1, 1, dtype=torch.float64)
    pp = q.clone()
    for _ in range(20000):  # the discrete Riccati iteration, to convergence
        k = torch.linalg.solve(r + bd.T @ pp @ bd, bd.T @ pp @ ad)
        pp = q + ad.T @ pp @ (ad - bd @ k)
    gains = torch.tensor(BALANCE_GAINS, dtype=torch.float64)
    torch.testing.assert_close(gains, -k[0], atol=6e-4, rtol=0)  # a = gains . state
    closed = ad + bd @ gains[None]
    assert torch.linalg.eigvals(closed).abs().max() < 1  # stable


def test_the_controller_alone_holds_every_pole_for_the_whole_episode():
    """No push: every episode runs to the step limit (the gains stabilise the default
    cart-pole from any reset state), and the pole ends near upright at the track centre."""
    env = CartPole(64, seed=0)
    data = collect(
        env, 1000, BalancingWalk(RandomWalk(seed=1), aim_prob=1.0, aim_spread=0.0), seed=0
    )
    assert int(data.episode_starts.sum()) == 64  # the first step of each env only
    end = data.driving_force[:, -100:]  # theta, omega, x, v
    assert end[..., 0].abs().max() < 0.01 and end[..., 2].abs().max() < 0.05


def test_the_push_makes_the_pole_sway_and_the_walk_mostly_holds_it():
    """With the push the angle spreads over the range a policy must hold, far longer
    episodes than the random walk's, and the angle is no copy of the angular velocity."""
    plain = collect(CartPole(64, seed=0), 1000, RandomWalk(seed=1), seed=0)
    held = collect(
        CartPole(64, seed=0), 1000, BalancingWalk(RandomWalk(seed=1), aim_prob=1.0, seed=2), seed=0
    )
    assert int(held.episode_starts.sum()) < int(plain.episode_starts.sum()) / 20
    theta, omega = held.driving_force[..., 0].flatten(), held.driving_force[..., 1].flatten()
    assert 0.03 < float(theta.abs().mean()) < 0.3
    r_held = torch.corrcoef(torch.stack((theta, omega)))[0, 1]
    p_theta, p_omega = plain.driving_force[..., 0].flatten(), plain.driving_force[..., 1].flatten()
    r_plain = torch.corrcoef(torch.stack((p_theta, p_omega)))[0, 1]
    assert abs(float(r_held)) < 0.3 < abs(float(r_plain))  # falling: omega grows with theta


def test_the_action_is_the_clamped_controller_plus_the_scaled_push():
    env = CartPole(16, seed=3)
    obs, _ = env.reset(seed=3)
    for _ in range(5):  # a state that is not the reset state
        obs, *_ = env.step(torch.zeros(16))
    walk = BalancingWalk(RandomWalk(seed=4), aim_prob=1.0, aim_spread=0.7, seed=5)
    s = env.state
    push = RandomWalk(seed=4)(obs, env)
    g = BALANCE_GAINS
    want = (g[0] * s.theta + g[1] * s.omega + g[2] * s.x + g[3] * s.v + 0.7 * push).clamp(-1, 1)
    walk.balancing = torch.ones(16, dtype=torch.bool)  # past the episode starts: balancing
    walk.generator = torch.Generator().manual_seed(5)
    torch.testing.assert_close(walk(obs, env), want)


def test_a_share_of_episodes_balances_no_share_is_the_plain_walk_and_a_seed_repeats():
    def run(walk):
        return collect(CartPole(32, seed=3), 300, walk, seed=3)

    plain = run(RandomWalk(seed=4)).actions
    torch.testing.assert_close(run(BalancingWalk(RandomWalk(seed=4), aim_prob=0.0)).actions, plain)
    half = run(BalancingWalk(RandomWalk(seed=4), aim_prob=0.5, seed=5))
    again = run(BalancingWalk(RandomWalk(seed=4), aim_prob=0.5, seed=5))
    torch.testing.assert_close(again.actions, half.actions)
    # the random walk's actions do not depend on the state, so an episode that does not
    # balance repeats the plain walk's actions exactly: about half the episodes differ
    balanced = (half.actions != plain)[half.episode_starts]
    assert balanced.numel() > 40
    assert 0.3 < float(balanced.float().mean()) < 0.7


def test_errors_name_the_argument_and_the_task():
    with pytest.raises(ArgumentError, match="aim_prob"):
        BalancingWalk(RandomWalk(), aim_prob=1.5)
    with pytest.raises(ArgumentError, match="aim_spread"):
        BalancingWalk(RandomWalk(), aim_prob=0.5, aim_spread=-0.1)
    env = Pong(2, 5, seed=0)
    obs, _ = env.reset(seed=0)
    with pytest.raises(TypeError, match="BalancingWalk.*CARTPOLE.*Pong"):
        BalancingWalk(RandomWalk(seed=0), aim_prob=1.0)(obs, env)

"""Cart-pole physics against an independent RK4, equation 3.2 and the episode ends."""

import math

import torch

from torch_sfa.envs import CartPole, CartPoleParams
from torch_sfa.envs import cartpole as C

G, L, MP, MC, DT = 9.81, 0.5, 0.1, 1.0, 0.02


def reference_step(s, force):
    """PyBrain's corrected cart-pole equations and classic RK4, in plain Python floats."""

    def f(y):
        th, om, _, v = y
        sin, cos = math.sin(th), math.cos(th)
        acc_th = (G * sin * (MC + MP) - (force + MP * L * om**2 * sin) * cos) / (
            4 / 3 * L * (MC + MP) - MP * L * cos**2
        )
        acc_x = (force - MP * L * (acc_th * cos - om**2 * sin)) / (MC + MP)
        return [om, acc_th, v, acc_x]

    k1 = f(s)
    k2 = f([a + DT / 2 * b for a, b in zip(s, k1, strict=True)])
    k3 = f([a + DT / 2 * b for a, b in zip(s, k2, strict=True)])
    k4 = f([a + DT * b for a, b in zip(s, k3, strict=True)])
    ks = zip(s, k1, k2, k3, k4, strict=True)
    return [a + DT / 6 * (p + 2 * q + 2 * r + w) for a, p, q, r, w in ks]


def test_matches_independent_rk4_float64():
    env = CartPole(8, dtype=torch.float64, seed=0)
    env.reset()
    gen = torch.Generator().manual_seed(1)
    ref = env.driving_force.tolist()
    compared = 0
    for _ in range(150):
        a = torch.rand(8, generator=gen, dtype=torch.float64) * 2.4 - 1.2  # beyond +-1: clamped
        _, _, term, trunc, info = env.step(a)
        got = env.driving_force.tolist()
        for i in range(8):
            if info["episode_starts"][i]:
                ref[i] = got[i]
                continue
            ref[i] = reference_step(ref[i], 50.0 * max(-1.0, min(1.0, float(a[i]))))
            assert max(abs(x - y) for x, y in zip(ref[i], got[i], strict=True)) < 1e-9
            compared += 1
    assert compared > 500


def test_reward_equation_3_2_by_hand():
    p = CartPoleParams(max_steps=1000)
    theta = torch.tensor([0.0, 0.04, 0.04, 0.06, 0.0, 0.71, -0.71, 0.0, 0.3, 0.0])
    x = torch.tensor([0.0, -0.04, 0.06, 0.0, 2.41, 0.0, 0.0, -2.41, 1.0, 0.0])
    n = torch.tensor([1, 10, 10, 10, 100, 250, 999, 1000, 1000, 1000])
    reward, term, trunc = C.reward_and_done(theta, x, n, p)
    expected = [0, 0, -1, -1, -1800, -1500, -2, 0, -1, 0]
    assert reward.tolist() == expected
    assert term.tolist() == [False] * 4 + [True] * 4 + [False] * 2
    assert trunc.tolist() == [False] * 8 + [True] * 2


def test_reset_ranges():
    env = CartPole(4000, seed=2)
    env.reset()
    s = env.state
    assert s.theta.abs().max() <= 0.2 and s.theta.abs().max() > 0.19
    assert s.x.abs().max() <= 0.5 and s.x.abs().max() > 0.49
    assert torch.all(s.omega == 0) and torch.all(s.v == 0)
    assert env.driving_force_names == ("theta", "omega", "x", "v")


def test_failure_terminates_and_penalises():
    env = CartPole(16, seed=3)
    env.reset()
    seen = torch.zeros(16, dtype=torch.bool)
    for _ in range(200):
        prev = env.state.steps.clone()
        _, r, term, trunc, info = env.step(torch.ones(16))
        assert not trunc.any()
        if term.any():
            torch.testing.assert_close(r[term], -2.0 * (1000 - (prev[term] + 1)).float())
        seen |= term
        assert torch.equal(info["episode_starts"], term)
        if seen.all():
            break
    assert seen.all()


def test_truncation_at_max_steps():
    env = CartPole(8, max_steps=4, seed=4)
    env.reset()
    for _ in range(4):
        _, _, term, trunc, info = env.step(torch.zeros(8))
    assert trunc.all() and not term.any() and info["episode_starts"].all()


def test_force_direction_and_clamp():
    env = CartPole(3, dtype=torch.float64, seed=5)
    env.reset()
    x0 = env.state.x.clone()
    env.step(torch.tensor([1.0, 5.0, -1.0], dtype=torch.float64))
    dx = env.state.x - x0
    assert dx[0] > 0 and dx[2] < 0
    # a = 5 is clamped to 1: same motion as a = 1 up to the different start state
    assert abs(float(env.state.v[1]) - float(env.state.v[0])) < 0.1

import math

import pytest
import torch

from torch_sfa.optim import HillClimber, hc_ask, hc_init, hc_tell


def sphere(x):
    return (x**2).sum(-1)


def test_improves_sphere():
    opt = HillClimber(torch.full((8, 5), 3.0, dtype=torch.float64), std=0.1, seed=0)
    start = float(sphere(opt.center).mean())
    for _ in range(500):
        x = opt.ask(4)
        opt.tell(x, -sphere(x))
    assert (sphere(opt.center) < 0.2 * start).all()
    assert all(isinstance(v, float) for v in opt.stats().values())


def test_temperature_zero_never_accepts_worse():
    g = torch.Generator().manual_seed(0)
    state = hc_init(torch.zeros(1000, 2, dtype=torch.float64), fitness=torch.tensor(0.0))
    x = hc_ask(state, 1, g)
    new = hc_tell(state, x, torch.full((1000, 1), -1e-3, dtype=torch.float64), g)
    assert torch.equal(new.center, state.center) and int(new.accepted_worse.sum()) == 0


@pytest.mark.parametrize("df, temperature", [(1.0, 1.0), (0.5, 2.0), (3.0, 1.5)])
def test_metropolis_acceptance_rate(df, temperature):
    n = 40000
    g = torch.Generator().manual_seed(1)
    state = hc_init(torch.zeros(n, 2, dtype=torch.float64), temperature=temperature, fitness=0.0)
    x = hc_ask(state, 1, g)
    new = hc_tell(state, x, torch.full((n, 1), -df, dtype=torch.float64), g)
    rate = float(new.accepted_worse.double().mean())
    p = math.exp(-df / temperature)
    assert abs(rate - p) < 4 * math.sqrt(p * (1 - p) / n) + 1e-3
    moved = (new.center != state.center).any(-1)
    assert torch.equal(moved, new.accepted_worse.bool())


def test_better_always_accepted_and_resume():
    a = HillClimber(torch.zeros(3), seed=3, temperature=0.5)
    x = a.ask(2)
    a.tell(x, torch.tensor([1.0, 2.0]))
    torch.testing.assert_close(a.center, x[1])
    b = HillClimber(torch.ones(3), seed=7)
    b.load_state_dict(a.state_dict())
    torch.testing.assert_close(a.ask(3), b.ask(3))


def test_bad_input():
    opt = HillClimber(torch.zeros(2, 3))
    x = opt.ask(2)
    with pytest.raises(ValueError, match="hc_tell: fitness contains NaN"):
        opt.tell(x, torch.tensor([[0.0, math.nan], [0.0, 0.0]]))
    with pytest.raises(ValueError, match=r"hc_tell: fitness must have shape \(2, 2\)"):
        opt.tell(x, torch.zeros(2))
    with pytest.raises(ValueError, match="hc_init: std must be a finite number > 0"):
        hc_init(torch.zeros(2), std=0.0)

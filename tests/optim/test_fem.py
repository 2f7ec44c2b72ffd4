import math

import pytest
import torch

from torch_sfa.errors import ArgumentError
from torch_sfa.optim import FEM, fem_ask, fem_init, fem_tell

D = torch.float64


def sphere(x):
    return (x**2).sum(-1)


def _ellipsoid(d=10, seed=0):
    g = torch.Generator().manual_seed(seed)
    q, _ = torch.linalg.qr(torch.randn(d, d, generator=g, dtype=D))
    scales = 100.0 ** (torch.arange(d, dtype=D) / (d - 1))  # condition 100
    return lambda x: (((x @ q) ** 2) * scales).sum(-1)


def _evals_to(f, target, budget, seeds=5, d=10, popsize=1):
    """Batch the seeds as independent searches of one state; evaluations to center f < target."""
    g = torch.Generator().manual_seed(1234)
    state = fem_init(torch.rand(seeds, d, generator=g, dtype=D) * 10 - 5, std=2.0)  # cov 4I
    hit = torch.full((seeds,), -1)
    for ev in range(popsize, budget + 1, popsize):
        x = fem_ask(state, popsize, g)
        state = fem_tell(state, x, -f(x))
        hit[(hit < 0) & (f(state.center) < target)] = ev
        if (hit > 0).all():
            break
    return hit


def test_sphere_10d_defaults_reach_1e6_in_5000_for_5_of_5():
    hit = _evals_to(sphere, 1e-6, 5000)
    assert (hit > 0).all(), hit


def test_rotated_ellipsoid_cond100_reaches_1e6_in_8000_for_5_of_5():
    hit = _evals_to(_ellipsoid(), 1e-6, 8000)
    assert (hit > 0).all(), hit


def test_batched_equals_separate_searches():
    g = torch.Generator().manual_seed(0)
    c = torch.randn(3, 4, generator=g, dtype=D)
    cov = torch.eye(4, dtype=D) * torch.tensor([1.0, 2.0, 0.5], dtype=D)[:, None, None]
    batched = fem_init(c, cov, window=8)
    single = [fem_init(c[i : i + 1], cov[i : i + 1], window=8) for i in range(3)]
    for _ in range(20):
        noise = torch.randn(3, 5, 4, generator=g, dtype=D)
        x = fem_ask(batched, 5, noise=noise)
        batched = fem_tell(batched, x, -sphere(x))
        for i in range(3):
            xi = fem_ask(single[i], 5, noise=noise[i : i + 1])
            single[i] = fem_tell(single[i], xi, -sphere(xi))
    for i in range(3):
        torch.testing.assert_close(batched.center[i], single[i].center[0], rtol=1e-12, atol=0)
        torch.testing.assert_close(batched.cov[i], single[i].cov[0], rtol=1e-12, atol=1e-300)


def test_covariance_stays_spd_for_1e5_updates():
    g = torch.Generator().manual_seed(1)
    state = fem_init(torch.randn(2, 5, generator=g, dtype=D), std=1.0)
    skew = torch.tensor([1.0, 1e2, 1e4, 1e-2, 1.0], dtype=D)
    for _ in range(50):  # 50 x 2000 = 10^5 online updates per search
        x = fem_ask(state, 2000, g)
        state = fem_tell(state, x, -((x**2) * skew).sum(-1))
        assert torch.isfinite(state.cov).all() and torch.isfinite(state.center).all()
        assert torch.equal(state.cov, state.cov.mT)
        assert not torch.linalg.cholesky_ex(state.cov)[1].any()
    assert int(state.count) == 10**5


def test_constant_fitness_no_nan_and_keeps_moving():
    g = torch.Generator().manual_seed(2)
    state = fem_init(torch.zeros(4, 6, dtype=D), std=1.0)
    start = state.center.clone()
    for _ in range(40):
        x = fem_ask(state, 50, g)
        state = fem_tell(state, x, torch.zeros(4, 50, dtype=D))
    step = torch.diagonal(state.cov, dim1=-2, dim2=-1).mean(-1).sqrt()
    assert torch.isfinite(state.cov).all()
    assert ((state.center - start).norm(dim=-1) > 0.1).all()  # not frozen
    # every sample gets the same mid utility: the search random-walks and slowly widens
    assert (step > 1.0).all() and (step < 20).all()


def test_diagonal_mode_samples_with_std_and_updates_variance():
    g = torch.Generator().manual_seed(3)
    var = torch.tensor([4.0, 0.25, 1.0], dtype=D)
    state = fem_init(torch.zeros(3, dtype=D), var, diagonal=True)
    x = fem_ask(state, 20000, g)
    torch.testing.assert_close(x.std(0), var.sqrt(), rtol=0.03, atol=0)
    for _ in range(30):
        x = fem_ask(state, 50, g)
        state = fem_tell(state, x, -sphere(x))
    off = state.cov - torch.diag_embed(torch.diagonal(state.cov))
    assert torch.equal(off, torch.zeros_like(off))
    assert float(sphere(state.center)) < 1e-2


def test_min_std_floor():
    g = torch.Generator().manual_seed(4)
    state = fem_init(torch.ones(2, 3, dtype=D), std=1.0, min_std=0.05)
    for _ in range(40):
        x = fem_ask(state, 50, g)
        state = fem_tell(state, x, -sphere(x))
    step = torch.diagonal(state.cov, dim1=-2, dim2=-1).mean(-1).sqrt()
    assert (step >= 0.05 * (1 - 1e-12)).all()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(window=1), "fem_init: window must be an int >= 2"),
        (dict(top_fraction=0.0), r"fem_init: top_fraction must be in \(0, 1\]"),
        (dict(top_fraction=1.2), r"fem_init: top_fraction must be in \(0, 1\]"),
        (dict(forget=1.5), "fem_init: forget"),
        (dict(std=-1.0), "fem_init: std must be finite and > 0"),
        (dict(cov=-torch.eye(2)), "fem_init: cov must be symmetric positive definite"),
    ],
)
def test_init_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        fem_init(torch.zeros(2), **kwargs)


def test_tell_bad_input():
    state = fem_init(torch.zeros(3, 2))
    x = fem_ask(state, 4)
    with pytest.raises(ValueError, match="fem_tell: fitness contains NaN"):
        fem_tell(state, x, torch.tensor([[0.0, math.nan, 0, 0]] * 3))
    with pytest.raises(ValueError, match=r"fem_tell: fitness must have shape \(3, 4\)"):
        fem_tell(state, x, torch.zeros(3, 5))
    with pytest.raises(ValueError, match="fem_tell: samples must have shape"):
        fem_tell(state, x[..., :1], torch.zeros(3, 4))
    with pytest.raises(ValueError, match="FEM.tell: expected samples"):
        FEM(torch.zeros(2)).tell(torch.zeros(3, 1, 2), torch.zeros(3, 1))


def test_class_shapes_stats_and_dtype():
    opt = FEM(torch.zeros(4, 3, dtype=torch.float32), std=0.5, seed=0)
    x = opt.ask(6)
    assert x.shape == (4, 6, 3) and x.dtype == torch.float32
    opt.tell(x, -sphere(x))
    assert opt.center.shape == (4, 3) and opt.center.dtype == torch.float32
    stats = opt.stats()
    assert all(isinstance(v, float) for v in stats.values())
    assert {"step_size", "cov_trace"} <= set(stats)
    one = FEM(torch.zeros(3), seed=0)
    y = one.ask(5)
    assert y.shape == (5, 3)
    one.tell(y, -sphere(y))
    assert one.center.shape == (3,)


def test_resume_is_exact():
    def steps(opt, n):
        for _ in range(n):
            x = opt.ask(7)
            opt.tell(x, -sphere(x))

    a = FEM(torch.full((3, 4), 2.0), std=1.0, seed=5)
    steps(a, 20)
    b = FEM(torch.full((3, 4), 2.0), std=1.0, seed=5)
    steps(b, 10)
    saved = b.state_dict()
    c = FEM(torch.zeros(3, 4), std=3.0, seed=99)
    c.load_state_dict(saved)
    steps(c, 10)
    assert torch.equal(a.center, c.center)
    assert torch.equal(a.state.cov, c.state.cov)
    assert torch.equal(a.ask(2), c.ask(2))


def _two_peaks(x):
    """A wide local peak (1) at the origin beside a narrow global one (10) at (1.5, 0)."""
    c = torch.tensor([1.5, 0.0], dtype=x.dtype)
    return torch.maximum(1 - 0.5 * (x**2).sum(-1), 10 - 20 * ((x - c) ** 2).sum(-1))


def _search_two_peaks(**restart):
    g = torch.Generator().manual_seed(0)
    state = fem_init(torch.zeros(64, 2, dtype=D), std=0.5, min_std=0.01, **restart)
    for _ in range(200):
        x = fem_ask(state, 10, g)
        state = fem_tell(state, x, _two_peaks(x))
    return state


def test_restarts_free_the_searches_stuck_on_a_local_peak():
    plain = _search_two_peaks()
    stuck = _two_peaks(plain.center) < 5
    assert 10 <= int(stuck.sum()) <= 54, "the case must have stuck and free searches"
    assert int(plain.restarts.sum()) == 0
    state = _search_two_peaks(restart_below=5.0, restart_after=200)
    assert (_two_peaks(state.center) > 9).all()
    restarted = state.restarts > 0
    assert restarted.any() and (~restarted).any()
    # a restart draws nothing: a search that never restarted took exactly the plain path
    assert torch.equal(state.center[~restarted], plain.center[~restarted])
    assert torch.equal(state.cov[~restarted], plain.cov[~restarted])


def test_a_restart_begins_at_the_start_after_restart_after_samples():
    start = torch.tensor([[1.0, 2.0], [3.0, 4.0]], dtype=D)
    state = fem_init(
        start,
        std=torch.tensor([[0.5, 0.5], [1.0, 2.0]], dtype=D),
        window=20,
        restart_below=5.0,
        restart_after=30,
    )
    g = torch.Generator().manual_seed(1)
    low_high = torch.tensor([[1.0], [9.0]], dtype=D)  # search 0 stays below 5, 1 above
    for told in (10, 20):
        x = fem_ask(state, 10, g)
        state = fem_tell(state, x, low_high.expand(2, 10) + 1e-3 * x[..., 0])
        assert state.age.tolist() == [told, told] and state.restarts.tolist() == [0, 0]
    assert not torch.equal(state.center[0], start[0])
    x = fem_ask(state, 10, g)
    state = fem_tell(state, x, low_high.expand(2, 10) + 1e-3 * x[..., 0])
    assert state.age.tolist() == [0, 30] and state.restarts.tolist() == [1, 0]
    assert torch.equal(state.center[0], start[0])
    assert torch.equal(state.cov[0], torch.diag(torch.tensor([0.25, 0.25], dtype=D)))
    assert not torch.equal(state.center[1], start[1])


def test_fem_reports_restarts_and_loads_a_state_saved_before_them():
    opt = FEM(torch.zeros(3, 2), std=0.5, seed=0, restart_below=1.0, restart_after=50)
    for _ in range(6):
        x = opt.ask(10)
        opt.tell(x, torch.zeros(3, 10))  # below 1 everywhere: all restart after 5 gens
    assert opt.restarts.tolist() == [1, 1, 1] and opt.stats()["restarts"] == 3.0
    saved = opt.state_dict()
    for k in ("age", "restarts", "start_center", "start_cov", "restart_below", "restart_after"):
        del saved[k]  # as a checkpoint written before restarts existed
    old = FEM(torch.zeros(3, 2), std=0.5, seed=0)
    old.load_state_dict(saved)
    assert torch.equal(old.center, opt.center) and old.restarts.tolist() == [0, 0, 0]
    x = old.ask(10)
    old.tell(x, torch.zeros(3, 10))  # no restart settings in it: none happen
    assert old.restarts.tolist() == [0, 0, 0]


@pytest.mark.parametrize(
    "kwargs, key",
    [
        (dict(restart_below=5.0), "restart_below"),
        (dict(restart_after=100), "restart_after"),
        (dict(restart_below=float("nan"), restart_after=100), "restart_below"),
        (dict(restart_below=1.0, restart_after=49), "restart_after"),
        (dict(restart_below=1.0, restart_after=60.5), "restart_after"),
        (dict(restart_below=1.0, restart_after=True), "restart_after"),
    ],
)
def test_bad_restart_settings_name_the_key(kwargs, key):
    with pytest.raises(ArgumentError, match=f"fem_init: {key}"):
        fem_init(torch.zeros(2), **kwargs)

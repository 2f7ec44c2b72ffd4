"""IncSFA: against known slow sources, batch PCA + SFA and batch SFA; convergence of the
whitening, forgetting, the chunk-boundary rule, state, feature identity, errors."""

from __future__ import annotations

import io
import math

import pytest
import torch
from torch import nn

import torch_sfa as ts
from torch_sfa.errors import ArgumentError
from torch_sfa.online import online_layers, online_sfa_stack, update

FREQS = (0.003, 0.007, 0.013)  # the slow sources, radians per step
D = 20


def _mixing(seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.linalg.qr(torch.randn(D, D, generator=g, dtype=torch.float64))[0]


def _mixture(n: int = 8, t: int = 16000, seed: int = 0, mix_seed: int = 7, speed: float = 1.0):
    """Three slow sinusoids (variances 4.5, 3.4, 2.4: the top principal components) and 17
    fast white-noise sources (variances 1 down to 0.04), rotated by a random orthogonal
    matrix, plus an offset; ``speed`` scales the slow frequencies. Returns (x (n, t, D),
    slow sources (n, t, 3))."""
    g = torch.Generator().manual_seed(seed)
    steps = torch.arange(t, dtype=torch.float64)[None, :, None]
    phase = torch.rand(n, 1, 3, generator=g, dtype=torch.float64) * 2 * math.pi
    amp = torch.tensor([3.0, 2.6, 2.2], dtype=torch.float64)
    freqs = torch.tensor(FREQS, dtype=torch.float64) * speed
    slow = torch.sin(steps * freqs + phase) * amp
    scale = torch.linspace(1.0, 0.2, D - 3, dtype=torch.float64)
    fast = torch.randn(n, t, D - 3, generator=g, dtype=torch.float64) * scale
    return torch.cat([slow, fast], -1) @ _mixing(mix_seed).T + 1.0, slow


def _corr(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """|corr| of column j of a with column j of b."""
    a = a.reshape(-1, a.shape[-1])
    b = b.reshape(-1, b.shape[-1])
    a, b = a - a.mean(0), b - b.mean(0)
    return ((a * b).sum(0) / (a.norm(dim=0) * b.norm(dim=0))).abs()


def _best(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """For each column of b, the best |corr| among the columns of a."""
    a = a.reshape(-1, a.shape[-1])
    b = b.reshape(-1, b.shape[-1])
    a, b = a - a.mean(0), b - b.mean(0)
    c = (a.T @ b) / (a.norm(dim=0)[:, None] * b.norm(dim=0))
    return c.abs().max(0).values


def _stream(layer, x, step: int = 50, starts=None):
    for a in range(0, x.shape[1], step):
        s = None if starts is None else starts[:, a : a + step]
        layer.update(x[:, a : a + step].float(), s)
    return layer


def _pca_sfa(x: torch.Tensor, p: int, k: int):
    """The batch reference of IncSFA: PCA to the top p directions, then batch SFA."""
    flat = x.reshape(-1, x.shape[-1])
    vecs = torch.linalg.eigh(torch.cov(flat.T, correction=0))[1][:, -p:]
    sfa = ts.SFA(k).fit(x @ vecs)
    return lambda z: sfa(z @ vecs)


def _canonical(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The canonical correlations of the column spans of a and b."""
    qa = torch.linalg.qr(a.reshape(-1, a.shape[-1]) - a.reshape(-1, a.shape[-1]).mean(0))[0]
    qb = torch.linalg.qr(b.reshape(-1, b.shape[-1]) - b.reshape(-1, b.shape[-1]).mean(0))[0]
    return torch.linalg.svdvals(qa.T @ qb)


def test_recovers_slow_sources_from_a_stream():
    x, slow = _mixture()
    # align="match" keeps SFA's features (slowest first here: source j is output j)
    layer = _stream(ts.IncSFA(3, whiten_dim=6, align="match"), x)  # 128000 frames, 8 x 50
    y = layer(x)
    assert bool((_corr(y, slow) > 0.99).all())
    assert bool((_corr(y, _pca_sfa(x, 6, 3)(x)) > 0.985).all())
    assert bool((_corr(y, ts.SFA(3).fit(x)(x)) > 0.99).all())
    assert bool((layer.delta[:-1] <= layer.delta[1:]).all())
    # the default, procrustes, keeps rotating its outputs onto the previous ones: the
    # same slow subspace, not necessarily one source per output
    rotated = _stream(ts.IncSFA(3, whiten_dim=6), x)
    assert float(_canonical(rotated(x), slow).min()) > 0.99


def test_fit_on_one_tensor_is_pca_then_sfa():
    x, _ = _mixture(t=4000)
    layer = ts.IncSFA(3, whiten_dim=6, matmul_dtype=torch.float64).fit(x)
    assert bool((_corr(layer(x), _pca_sfa(x, 6, 3)(x)) > 0.999).all())
    y = layer(x).reshape(-1, 3)
    assert torch.allclose(y.mean(0), torch.zeros(3, dtype=torch.float64), atol=1e-8)
    assert torch.allclose(y.var(0, correction=0), torch.ones(3, dtype=torch.float64), rtol=0.02)


def test_whitening_converges_to_batch_pca_without_forgetting():
    x, _ = _mixture()
    layer = _stream(ts.IncSFA(3, whiten_dim=6), x)
    flat = x.reshape(-1, D)
    vals, vecs = torch.linalg.eigh(torch.cov(flat.T, correction=0))
    est = layer._est
    cov = torch.cov(flat.T, correction=0)
    captured = torch.trace(est["U"].T @ cov @ est["U"]) / vals[-6:].sum()
    # the variance the whitening keeps, against batch PCA's top 6; the 6th eigenvalue (0.81)
    # sits next to the 7th (0.72), where 1/n power steps converge slowly
    assert float(captured) > 0.99
    overlap = torch.linalg.svdvals(est["U"][:, :3].T @ vecs[:, -3:])
    assert float(overlap.min()) > 0.9999  # the slow sources' directions
    assert torch.allclose(est["lam"][:3], vals.flip(0)[:3], rtol=1e-3)
    assert torch.allclose(est["mean"], flat.mean(0), atol=1e-5)
    assert torch.allclose(layer.mean, flat.mean(0), atol=1e-5)


def test_full_whitening_in_float64_is_batch_sfa():
    """whiten_dim = D: the subspace is everything, so every estimate is exact."""
    x, _ = _mixture(t=2000)
    layer = ts.IncSFA(3, whiten_dim=D, align="none", matmul_dtype=torch.float64)
    _stream(layer, x.double())
    ref = ts.SFA(3).fit(x)
    assert bool((_corr(layer(x), ref(x)) > 1 - 1e-9).all())
    assert torch.allclose(layer.delta, ref.delta, rtol=1e-7)


def test_fit_on_a_list_of_chunks_never_crosses_them():
    """torch_sfa.fit on a chunk list: no differences across chunks (as SFA); at full width
    in float64 the result is SFA's on the same list."""
    x, _ = _mixture(n=4, t=600)
    chunks = [x[:, :250], x[:, 250:400], x[:, 400:]]
    layer = ts.IncSFA(3, whiten_dim=D, align="none", matmul_dtype=torch.float64)
    ts.fit(nn.Sequential(layer), chunks)
    ref = ts.SFA(3).fit(chunks)
    assert layer._est["nd"] == 4 * (600 - 3)
    assert bool((_corr(layer(x), ref(x)) > 1 - 1e-9).all())


def test_forgetting_tracks_a_switch_of_the_mixing():
    x, _ = _mixture(t=4000, speed=4)
    x2, slow2 = _mixture(t=12000, seed=1, mix_seed=8, speed=4)  # 12 half-lives
    # a large change: "match" lets new features take the slots; "procrustes" (the
    # default) recovers the slow subspace but keeps its outputs rotated like the old ones
    tracking = _stream(ts.IncSFA(3, whiten_dim=6, half_life=8000, align="match"), x)
    rotated = _stream(ts.IncSFA(3, whiten_dim=6, half_life=8000), x)
    frozen = _stream(ts.IncSFA(3, whiten_dim=6, align="match"), x)
    before = _best(tracking(x2[:, :2000]), slow2[:, :2000])
    for layer in (tracking, rotated, frozen):
        _stream(layer, x2)
    tail, tail_slow = x2[:, -2000:], slow2[:, -2000:]
    assert float(before.min()) < 0.85  # the old features do not fit the new mixing
    assert bool((_best(tracking(tail), tail_slow) > 0.99).all())
    assert float(_canonical(rotated(tail), tail_slow).min()) > 0.99
    assert float(_best(frozen(tail), tail_slow).min()) < 0.9  # 1/n averaging lags


def test_chunk_boundary_rule():
    """The difference across two chunks is counted unless the next chunk starts episodes
    or holds other sequences (full whitening in float64: the moments are exact)."""
    x, _ = _mixture(n=4, t=200)
    x = x.double()

    def moments(*chunks):
        layer = ts.IncSFA(3, whiten_dim=D, matmul_dtype=torch.float64)
        for c, s in chunks:
            layer.update(c, s)
        est = layer._est
        return est["nd"], est["U"] @ est["G"] @ est["U"].T

    whole = moments((x, None))
    split = moments((x[:, :120], None), (x[:, 120:], None))
    assert whole[0] == split[0] == 4 * 199
    assert torch.allclose(whole[1], split[1], atol=1e-12)
    starts = torch.zeros(4, 80, dtype=torch.bool)
    starts[:, 0] = True
    cut = moments((x[:, :120], None), (x[:, 120:], starts))
    assert cut[0] == 4 * 198
    dx = torch.cat([x[:, :120].diff(dim=1), x[:, 120:].diff(dim=1)], 1).reshape(-1, D)
    assert torch.allclose(cut[1], dx.T @ dx / dx.shape[0], atol=1e-12)
    other = moments((x[:, :120], None), (x[:2, 120:], None))  # 2 sequences now, not 4
    assert other[0] == 4 * 119 + 2 * 79


def test_state_dict_round_trip_resumes_bit_exactly():
    x, _ = _mixture(n=4, t=900)
    layer = _stream(ts.IncSFA(3, whiten_dim=6, half_life=3000), x[:, :500])
    buf = io.BytesIO()
    torch.save(layer.state_dict(), buf)
    buf.seek(0)
    other = ts.IncSFA(3, whiten_dim=6, half_life=3000)
    other.load_state_dict(torch.load(buf, weights_only=True))
    assert other.solves == layer.solves
    _stream(layer, x[:, 500:])
    _stream(other, x[:, 500:])  # continues across the boundary from the saved last frames
    for name in ("mean", "projection", "delta"):
        assert torch.equal(getattr(layer, name), getattr(other, name))


def test_small_changes_of_the_data_make_small_changes_of_the_outputs():
    x, _ = _mixture(t=4000)
    g = torch.Generator().manual_seed(3)
    nudged = x + 1e-3 * torch.randn(x.shape, generator=g, dtype=torch.float64)
    a = _stream(ts.IncSFA(3, whiten_dim=6), x)
    b = _stream(ts.IncSFA(3, whiten_dim=6), nudged)
    diff = (a(x) - b(x)).abs().max()
    assert float(diff) < 0.05  # outputs have unit variance
    # continuous updates keep order and sign: each output follows itself, positively
    layer = _stream(ts.IncSFA(3, whiten_dim=6), x[:, :2000])
    for t0 in range(2000, 4000, 500):
        y0 = layer(x)
        _stream(layer, x[:, t0 : t0 + 500])
        y1 = layer(x).reshape(-1, 3)
        y0 = y0.reshape(-1, 3)
        r = ((y0 - y0.mean(0)) * (y1 - y1.mean(0))).mean(0) / (y0.std(0) * y1.std(0))
        assert bool((r > 0.99).all())


def test_module_casts_keep_the_float64_estimates():
    x, _ = _mixture(n=2, t=600)
    layer = ts.IncSFA(3, whiten_dim=6).fit(x[:, :300].float())
    layer.to("cpu").float()
    assert layer.projection.dtype == torch.float32
    assert all(v.dtype == torch.float64 for v in layer._est.values() if torch.is_tensor(v))
    layer.update(x[:, 300:].float())
    assert layer.projection.dtype == torch.float64 and layer(x.float()).dtype == torch.float32


def test_forward_is_differentiable_and_keeps_leading_dims():
    x, _ = _mixture(n=2, t=600)
    layer = ts.IncSFA(3, whiten_dim=6).fit(x.float())
    z = x[:1, :5].float().requires_grad_()
    y = layer(z)
    assert y.shape == (1, 5, 3)
    y.sum().backward()
    assert z.grad is not None and bool(z.grad.abs().sum() > 0)


def test_fit_and_update_in_a_stack():
    x, _ = _mixture(n=4, t=1000)
    x = x.float()
    stack = nn.Sequential(ts.IncSFA(4, whiten_dim=8), ts.QuadraticExpansion(), ts.IncSFA(3))
    ts.fit(stack, x[:, :500])
    assert [m.solves for m in online_layers(stack)] == [1, 1]
    for schedule in ("cascade", "sweep", "swap"):
        update(stack, x[:, 500:750], schedule=schedule)
    assert [m.solves for m in online_layers(stack)] == [4, 4]  # every chunk, every schedule
    assert stack(x).shape == (4, 1000, 3)


def test_online_sfa_stack_of_incsfa():
    stack = online_sfa_stack(kind="incsfa", whiten_dim=40, half_life=1000)
    layers = online_layers(stack)
    assert len(layers) == 5 and all(isinstance(m, ts.IncSFA) for m in layers)
    assert layers[0].whiten_dim == 40 and layers[0].half_life == 1000 and layers[0].clip
    with pytest.raises(ArgumentError) as err:
        online_sfa_stack(kind="other")
    assert err.value.name == "kind"
    with pytest.raises(ArgumentError) as err:
        online_sfa_stack(kind="incsfa", window=100)
    assert err.value.name == "window"
    with pytest.raises(ArgumentError) as err:
        online_sfa_stack(kind="incsfa", whiten_dim=8)
    assert err.value.name == "whiten_dim"


def test_clip_bounds_whiten_dim_and_zero_fills_missing_outputs():
    x, _ = _mixture(n=2, t=400)
    layer = ts.IncSFA(8, whiten_dim=30, clip=True).fit(x[..., :5].float())
    assert layer._est["U"].shape == (5, 5)
    assert bool((layer.projection[:, 5:] == 0).all()) and bool(layer.delta[5:].isinf().all())


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"out_features": 0}, "out_features"),
        ({"out_features": None}, "out_features"),
        ({"out_features": 3, "whiten_dim": 2}, "whiten_dim"),
        ({"out_features": 3, "whiten_dim": 0}, "whiten_dim"),
        ({"out_features": 3, "half_life": 0}, "half_life"),
        ({"out_features": 3, "half_life": float("nan")}, "half_life"),
        ({"out_features": 3, "align": "best"}, "align"),
        ({"out_features": 3, "matmul_dtype": torch.float16}, "matmul_dtype"),
        ({"out_features": 3, "rank_tol": 1.5}, "rank_tol"),
    ],
)
def test_bad_arguments_name_the_layer_and_argument(kwargs, name):
    with pytest.raises(ArgumentError) as err:
        ts.IncSFA(**kwargs)
    assert err.value.name == name and "IncSFA" in str(err.value)


def test_bad_input_errors():
    layer = ts.IncSFA(3, whiten_dim=6)
    with pytest.raises(ts.NotFittedError, match="IncSFA"):
        layer(torch.zeros(4, D))
    with pytest.raises(ValueError, match=r"IncSFA.*\(\.\.\., T, D\)"):
        layer.update(torch.zeros(D))
    with pytest.raises(ValueError, match="IncSFA.*NaN"):
        layer.update(torch.full((2, 50, D), float("nan")))
    with pytest.raises(ValueError, match="IncSFA.*more than whiten_dim"):
        layer.update(torch.randn(1, 5, D))
    with pytest.raises(ArgumentError, match="IncSFA") as err:
        ts.IncSFA(3, whiten_dim=30).update(torch.randn(2, 50, D))
    assert err.value.name == "whiten_dim"
    with pytest.raises(ValueError, match="IncSFA.*no time differences"):
        ts.IncSFA(3, whiten_dim=6).fit(torch.randn(20, 1, D))
    waiting = ts.IncSFA(3, whiten_dim=6).update(torch.randn(20, 1, D))  # no difference yet
    assert not waiting.is_fitted and waiting.solves == 0
    assert waiting.update(torch.randn(20, 1, D)).is_fitted  # across the chunk boundary
    with pytest.raises(ValueError, match="IncSFA.*episode_starts"):
        layer.update(torch.randn(2, 50, D), torch.zeros(2, 49, dtype=torch.bool))
    layer.update(torch.randn(2, 50, D))
    with pytest.raises(ValueError, match="IncSFA.*width changed"):
        layer.update(torch.randn(2, 50, D + 1))
    with pytest.raises(ValueError, match="IncSFA.*usable"):
        ts.IncSFA(3, whiten_dim=3).fit(torch.zeros(2, 50, D))

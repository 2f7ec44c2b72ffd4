"""The fast fit (Cholesky whitening, float32 products) against a float64 reference fit."""

import sys
from pathlib import Path

import pytest
import torch

import torch_sfa.layers.linalg as linalg
from torch_sfa import SFA, fit, sfa_stack
from torch_sfa.envs import Pong
from torch_sfa.envs.collect import collect

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_layers import blob_frames  # noqa: E402

from .conftest import random_walk  # noqa: E402


def _stack(matmul_dtype: torch.dtype) -> torch.nn.Sequential:
    model = sfa_stack(seed=0)
    for m in model:
        if isinstance(m, SFA):
            m.matmul_dtype = matmul_dtype
    return model


def _reference(x, monkeypatch) -> torch.Tensor:
    """The slow path: float64 products, eigh whitening and full eigh solves in every SFA."""
    with monkeypatch.context() as mp:
        mp.setattr(linalg, "_full_rank_floor", lambda corr, tol: None)
        mp.setattr(linalg, "_SUBSPACE_FROM", 10**9)
        return fit(_stack(torch.float64), x)(x)


def _abs_corr(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    a, b = a.reshape(-1, a.shape[-1]).double(), b.reshape(-1, b.shape[-1]).double()
    a = (a - a.mean(0)) / a.std(0, correction=0)
    b = (b - b.mean(0)) / b.std(0, correction=0)
    return (a * b).mean(0).abs()


def _check(x, monkeypatch, min_corr=0.9999) -> None:
    ref = _reference(x, monkeypatch)
    for dtype in (torch.float64, torch.float32):
        y = fit(_stack(dtype), x)(x)
        corr = _abs_corr(y, ref)
        assert float(corr.min()) >= min_corr, (dtype, corr.min(), corr.argmin())


def pong_frames(size: int, frames: int) -> torch.Tensor:
    envs = 8
    return collect(Pong(envs, size, seed=0), frames // envs, seed=1).frames


def test_cholesky_and_eigh_whitening_agree():
    x = random_walk(2000, 12, seed=2)
    fast = SFA().fit(x)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(linalg, "_full_rank_floor", lambda corr, tol: None)
        slow = SFA().fit(x)
    torch.testing.assert_close(fast.delta, slow.delta, rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(fast.projection, slow.projection, rtol=1e-7, atol=1e-9)


def test_near_singular_input_takes_the_eigh_path(monkeypatch):
    x = random_walk(2000, 6, seed=3)
    x = torch.cat([x, x[:, :1] + 1e-9 * random_walk(2000, 1, seed=4)], -1)
    calls = []
    orig = linalg._full_rank_floor
    monkeypatch.setattr(linalg, "_full_rank_floor", lambda c, t: calls.append(orig(c, t)))
    assert int(SFA().fit(x).rank_deficit) == 1  # the 1e-9 direction is below 1e-10 * largest
    assert calls == [None]


def test_fast_fit_matches_reference_on_blob_frames(monkeypatch):
    _check(blob_frames(6000, 10, seed=0, device=torch.device("cpu")), monkeypatch)


def test_fast_fit_matches_reference_on_pong_10x10(monkeypatch):
    _check(pong_frames(10, 8000), monkeypatch)


@pytest.mark.slow
def test_fast_fit_matches_reference_on_benchmark_data(monkeypatch):
    _check(blob_frames(20000, 50, seed=0, device=torch.device("cpu")), monkeypatch)


@pytest.mark.slow
def test_fast_fit_matches_reference_on_pong_50x50(monkeypatch):
    _check(pong_frames(50, 20000), monkeypatch)


@pytest.mark.parametrize("d", [5, 700])
def test_add_gram_upper_strips_equal_the_full_product(d):
    x = torch.randn(50, d, dtype=torch.float64, generator=torch.Generator().manual_seed(d))
    acc = torch.zeros(d, d, dtype=torch.float64)
    linalg.add_gram(acc, x)
    linalg.add_gram(acc, x)
    torch.testing.assert_close(linalg.symmetric(acc), 2 * x.T @ x, rtol=1e-12, atol=1e-12)


def test_slowest_subspace_iteration_matches_eigh(monkeypatch):
    monkeypatch.setattr(linalg, "_SUBSPACE_FROM", 100)
    g = torch.Generator().manual_seed(0)
    q = torch.linalg.qr(torch.randn(400, 400, generator=g, dtype=torch.float64))[0]
    vals = torch.linspace(0.01, 4, 400, dtype=torch.float64) ** 2
    m = (q * vals) @ q.T
    got_vals, got_vecs = linalg.slowest(m, 8)
    torch.testing.assert_close(got_vals, vals[:8], rtol=1e-10, atol=0)
    cos = (got_vecs * q[:, :8]).sum(0).abs()
    torch.testing.assert_close(cos, torch.ones(8, dtype=torch.float64), rtol=0, atol=1e-10)


def test_slowest_falls_back_to_eigh_when_not_positive_definite(monkeypatch):
    monkeypatch.setattr(linalg, "_SUBSPACE_FROM", 100)
    m = torch.diag(torch.linspace(-1, 1, 400, dtype=torch.float64))
    vals, _ = linalg.slowest(m, 4)
    torch.testing.assert_close(vals, torch.linspace(-1, 1, 400, dtype=torch.float64)[:4])


def _spd(d: int, vals: torch.Tensor, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    q = torch.linalg.qr(torch.randn(d, d, generator=g, dtype=torch.float64))[0]
    return (q * vals) @ q.T


def test_pencil_slowest_matches_the_generalized_eigenproblem():
    d, k = 300, 8
    b = _spd(d, torch.logspace(-3, 1, d, dtype=torch.float64), 1)
    a = _spd(d, torch.linspace(0.01, 4, d, dtype=torch.float64), 2)
    chol = torch.linalg.cholesky(b)
    half = torch.linalg.solve_triangular(chol, a, upper=False)
    m = torch.linalg.solve_triangular(chol, half.T, upper=False)  # chol^-1 a chol^-T
    ref_vals, ref_vecs = torch.linalg.eigh(linalg.symmetric_part(m))
    ref = torch.linalg.solve_triangular(chol.T, ref_vecs[:, :k], upper=True)
    got = linalg.pencil_slowest(a, b, k, floor=0.5e-3)
    assert got is not None
    vals, vecs = got
    torch.testing.assert_close(vals, ref_vals[:k], rtol=1e-10, atol=0)
    eye = torch.eye(k, dtype=torch.float64)
    torch.testing.assert_close(vecs.T @ b @ vecs, eye, rtol=0, atol=1e-10)  # b-orthonormal
    cos = (vecs.T @ b @ ref).diagonal().abs()
    torch.testing.assert_close(cos, torch.ones(k, dtype=torch.float64), rtol=0, atol=1e-10)


def test_pencil_slowest_gives_up_on_an_indefinite_a():
    b = torch.eye(200, dtype=torch.float64)
    a = torch.diag(torch.linspace(-1, 1, 200, dtype=torch.float64))
    assert linalg.pencil_slowest(a, b, 4, floor=0.5) is None


@pytest.mark.parametrize("smallest", [1e-3, 1e-9, 1e-12])
def test_full_rank_floor_never_keeps_what_the_eigenvalue_rule_drops(smallest):
    d, tol = 60, 1e-10
    vals = torch.cat([torch.tensor([smallest]), torch.linspace(0.5, 3.0, d - 1)]).double()
    corr = _spd(d, vals, 3)
    floor = linalg._full_rank_floor(corr, tol)
    lam = torch.linalg.eigvalsh(corr)
    kept_by_eigh = bool(linalg._kept(lam, tol).all())
    if floor is not None:  # certified: every eigenvalue is above the floor and kept by eigh
        assert kept_by_eigh and float(lam[0]) > floor >= tol * float(lam[-1])
    assert (floor is not None) == (smallest >= 1e-9)  # tight: 1e-9 is 3.3x above tol * 3


def _count_pencil_calls(monkeypatch) -> list[int]:
    """Inputs from 100 columns on count as large; the list grows by one per pencil solve."""
    calls: list[int] = []
    orig = linalg.pencil_slowest
    monkeypatch.setattr(linalg, "_SUBSPACE_FROM", 100)
    monkeypatch.setattr(linalg, "pencil_slowest", lambda *a, **k: calls.append(1) or orig(*a, **k))
    return calls


def test_large_full_rank_sfa_takes_the_pencil_and_matches_eigh(monkeypatch):
    x = random_walk(3000, 200, seed=5)
    calls = _count_pencil_calls(monkeypatch)
    fast = SFA(10).fit(x)
    assert calls == [1]
    monkeypatch.setattr(linalg, "_SUBSPACE_FROM", 10**9)
    slow = SFA(10).fit(x)
    torch.testing.assert_close(fast.delta, slow.delta, rtol=1e-9, atol=0)
    torch.testing.assert_close(fast.projection, slow.projection, rtol=1e-6, atol=1e-9)


def test_many_features_of_a_large_input_skip_the_pencil(monkeypatch):
    x = random_walk(3000, 150, seed=6)
    calls = _count_pencil_calls(monkeypatch)
    sfa = SFA(60).fit(x)  # 3 * (2 * 60 + 32) > 150: a full eigh is cheaper
    assert calls == [] and sfa.projection.shape == (150, 60)

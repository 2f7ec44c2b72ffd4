"""Constructor arguments: ArgumentError names the owner and argument; seeds default to None;
Noise's relative choice and its bool aliases."""

import inspect

import pytest
import torch

from torch_sfa import (
    PCA,
    SFA,
    FastICA,
    Noise,
    PolynomialExpansion,
    TimeFrames,
    Whitening,
    pca_ica_stack,
    pca_stack,
    sfa_stack,
)
from torch_sfa.errors import ArgumentError

INF, NAN = float("inf"), float("nan")


def _raises(make, owner, name, value):
    with pytest.raises(ArgumentError) as info:
        make()
    err = info.value
    assert (err.owner, err.name) == (owner, name)
    assert err.value is value  # the very object passed (nan included)
    assert isinstance(err, ValueError) and str(err).startswith(f"{owner}: {name} ")


SFA_STACK = [
    ("noise_std", INF),
    ("noise_std", NAN),
    ("noise_std", -0.1),
    ("input_noise_std", INF),
    ("input_noise_std", NAN),
    ("input_noise_std", -1.0),
    ("layers", 0),
    ("layers", 2.0),
    ("out_features", 0),
    ("out_features", True),
    ("degree", 0),
    ("noise_relative", "pixel"),
    ("noise_relative", 1),
    ("input_noise_relative", "relative"),
    ("seed", "0"),
    ("matmul_dtype", "half"),
    ("matmul_dtype", torch.float16),
    ("top_lags", (1,)),
    ("top_lags", 20),
    ("top_lag_outputs", 4),
]


@pytest.mark.parametrize(("name", "value"), SFA_STACK, ids=[f"{n}={v!r}" for n, v in SFA_STACK])
def test_sfa_stack_names_its_own_argument(name, value):
    _raises(lambda: sfa_stack(**{name: value}), "sfa_stack", name, value)


def test_sfa_stack_products_are_float32_unless_asked():
    dtypes = {m.matmul_dtype for m in sfa_stack(layers=2) if isinstance(m, SFA)}
    assert dtypes == {torch.float32}
    for given in ("float64", torch.float64):
        stack = sfa_stack(layers=2, matmul_dtype=given)
        assert {m.matmul_dtype for m in stack if isinstance(m, SFA)} == {torch.float64}


def test_sfa_stack_top_lags_reach_only_the_last_sfa():
    stack = sfa_stack(layers=3, top_lags=[40, 10, 20], matmul_dtype="float64")
    lags = [m.lags for m in stack if isinstance(m, SFA)]
    assert lags == [(), (), (10, 20, 40)]
    assert stack[-1].matmul_dtype == torch.float64 and stack[-1].clip
    assert stack[-1].lag_outputs is None
    stack = sfa_stack(layers=2, top_lags=[10], top_lag_outputs=6)
    assert (stack[-1].lags, stack[-1].lag_outputs) == ((10,), 6)
    assert all(m.lags == () for m in sfa_stack(layers=3) if isinstance(m, SFA))


def test_sfa_stack_checks_arguments_of_layers_it_does_not_build():
    # layers=1 builds no later Noise, but noise_std=inf is still a bad config value
    _raises(lambda: sfa_stack(layers=1, noise_std=INF), "sfa_stack", "noise_std", INF)


PCA_ICA = [("out_features", 0), ("fun", "gauss"), ("max_iter", 0), ("tol", 0.0), ("tol", INF)]


@pytest.mark.parametrize(("name", "value"), PCA_ICA, ids=[f"{n}={v!r}" for n, v in PCA_ICA])
def test_pca_ica_stack_names_its_own_argument(name, value):
    _raises(lambda: pca_ica_stack(**{name: value}), "pca_ica_stack", name, value)


@pytest.mark.parametrize("value", [0, -3, 2.5, None])
def test_pca_stack_names_its_argument(value):
    _raises(lambda: pca_stack(value), "pca_stack", "out_features", value)


@pytest.mark.parametrize("std", [INF, -INF, NAN, -1.0, True, "0.1"])
def test_noise_rejects_bad_std(std):
    _raises(lambda: Noise(std), "Noise", "std", std)


def test_noise_rejects_bad_relative_seed_and_generator():
    _raises(lambda: Noise(0.1, relative="pixel"), "Noise", "relative", "pixel")
    _raises(lambda: Noise(0.1, relative=None), "Noise", "relative", None)
    _raises(lambda: Noise(0.1, seed=1.5), "Noise", "seed", 1.5)
    g = torch.Generator()
    _raises(lambda: Noise(0.1, seed=1, generator=g), "Noise", "generator", g)


LAYER_CASES = [
    (lambda: SFA(0), "SFA", "out_features", 0),
    (lambda: PCA(2.5), "PCA", "out_features", 2.5),
    (lambda: Whitening(rank_tol=1.0), "Whitening", "rank_tol", 1.0),
    (lambda: SFA(matmul_dtype=torch.int64), "SFA", "matmul_dtype", torch.int64),
    (lambda: FastICA(fun="gauss3"), "FastICA", "fun", "gauss3"),
    (lambda: FastICA(max_iter=0), "FastICA", "max_iter", 0),
    (lambda: PolynomialExpansion(0), "PolynomialExpansion", "degree", 0),
    (lambda: TimeFrames(0), "TimeFrames", "frames", 0),
    (lambda: TimeFrames(2, gap=0), "TimeFrames", "gap", 0),
]


@pytest.mark.parametrize(("make", "owner", "name", "value"), LAYER_CASES)
def test_layers_name_the_bad_argument(make, owner, name, value):
    _raises(make, owner, name, value)


@pytest.mark.parametrize(
    ("func", "param"),
    [(Noise, "seed"), (FastICA, "seed"), (sfa_stack, "seed"), (pca_ica_stack, "seed")],
    ids=lambda v: getattr(v, "__name__", v),
)
def test_seeds_default_to_none(func, param):
    assert inspect.signature(func).parameters[param].default is None


def test_unseeded_layers_keep_seed_none():
    assert FastICA().seed is None
    assert pca_ica_stack()[1].seed is None
    assert all(m.seed is None for m in sfa_stack() if isinstance(m, Noise))


@pytest.mark.parametrize(("alias", "mode"), [(False, "none"), (True, "feature")])
def test_noise_relative_bool_aliases(alias, mode):
    x = torch.randn(500, 4, dtype=torch.float64) * 3 + 10
    assert Noise(0.1, relative=alias).relative == mode
    assert torch.equal(Noise(0.1, relative=alias, seed=2)(x), Noise(0.1, relative=mode, seed=2)(x))


def test_noise_relative_modes_scale_differently():
    x = torch.randn(2000, 4, dtype=torch.float64) * 3
    y = {m: Noise(0.1, relative=m, seed=2)(x) - x for m in ("none", "feature", "total")}
    assert y["none"].std() == pytest.approx(0.1, rel=0.05)
    assert y["feature"].std() == pytest.approx(0.3, rel=0.05)
    assert y["total"].std() == pytest.approx(0.6, rel=0.05)  # sqrt(4 features) x 0.3
    assert Noise(0.1).relative == "none"


def test_sfa_stack_relative_aliases_and_names():
    stack = sfa_stack(layers=2, noise_relative=False, input_noise_relative=True, seed=0)
    assert (stack[0].relative, stack[2].relative) == ("feature", "none")
    default = sfa_stack(layers=2)
    assert (default[0].relative, default[2].relative) == ("total", "feature")
    assert (stack[0].seed, stack[2].seed) == (0, 1)

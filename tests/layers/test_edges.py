"""The layers and torch_sfa.fit at their edges (issue 12, "Defects found"): inference mode,
interrupted fits, containers, modes, bad arguments at entry, reseeding, partial states."""

import math

import pytest
import torch
from torch import nn

from torch_sfa import (
    PCA,
    SFA,
    FastICA,
    Noise,
    NotFittedError,
    PolynomialExpansion,
    TimeFrames,
    Whitening,
    fit,
    sfa_stack,
)
from torch_sfa.errors import ArgumentError
from torch_sfa.stacks import pca_ica_stack

from .conftest import random_walk

X = random_walk(300, 6, seed=0, batch=2)


def _small_stack(seed=0):
    return sfa_stack(layers=3, out_features=4, seed=seed)


def _state(module):
    return {k: v.clone() for k, v in module.state_dict().items()}


def _same(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def _grad_forward(model, x):
    x = x.clone().requires_grad_()
    model(x).square().sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()


# -- inference mode ---------------------------------------------------------------------
@pytest.mark.parametrize("make", [_small_stack, lambda: pca_ica_stack(3, seed=0)])
def test_fit_under_inference_mode_gives_ordinary_buffers(make):
    reference = fit(make(), X)
    with torch.inference_mode():
        model = fit(make(), X)  # built and fitted inside
        inside = model(X)
    assert not any(b.is_inference() for b in model.buffers())
    assert _same(_state(model), _state(reference))
    torch.testing.assert_close(inside, reference(X))
    _grad_forward(model, X)  # later forwards with autograd work


def test_forward_under_inference_mode_then_with_autograd():
    model = fit(_small_stack(), X)
    for x in (X, X.float()):
        with torch.inference_mode():
            assert model(x).is_inference()
        _grad_forward(model, x)  # the projection cached under inference mode serves it
    with torch.inference_mode():
        model(X)  # and back


def test_layer_fit_and_load_under_inference_mode():
    with torch.inference_mode():
        layer = SFA(3).fit(X)
        loaded = SFA(3)
        loaded.load_state_dict(layer.state_dict())
        built_inside = SFA(3)
    built_inside.load_state_dict(layer.state_dict())  # loaded outside
    for m in (layer, loaded, built_inside):
        assert not any(b.is_inference() for b in m.buffers())
        _grad_forward(m, X)


# -- interrupted fits -------------------------------------------------------------------
class _Interrupt:
    """on_layer that stops the fit (as Ctrl-C would) after the first fitted layer."""

    def __call__(self, i, m):
        raise KeyboardInterrupt


def _fitted(model):
    return [m.is_fitted for m in model if isinstance(m, SFA)]


@pytest.mark.parametrize("streaming", [False, True])
def test_interrupted_refit_leaves_the_unfinished_layers_unfitted(streaming):
    data = (lambda: iter([X[:, :150], X[:, 150:]])) if streaming else X
    model = fit(_small_stack(), data)
    with pytest.raises(KeyboardInterrupt):
        fit(model, data, on_layer=_Interrupt())
    assert _fitted(model) == [True, False, False] and not model.training
    with pytest.raises(NotFittedError):
        model(X)


@pytest.mark.parametrize("streaming", [False, True])
def test_interrupt_inside_a_layer_fit_unfits_it_and_the_rest(streaming):
    data = (lambda: iter([X[:, :150], X[:, 150:]])) if streaming else X
    model = fit(_small_stack(), data)
    second = model[4]

    def stop(chunk, starts=None):
        raise KeyboardInterrupt

    second.partial_fit = stop
    with pytest.raises(KeyboardInterrupt):
        fit(model, data)
    del second.partial_fit
    assert _fitted(model) == [True, False, False]
    assert second._stats is None  # no half-accumulated statistics left behind
    fit(model, data)
    assert _fitted(model) == [True, True, True]


# -- containers ---------------------------------------------------------------------------
class _Wrapper(nn.Module):
    def __init__(self):
        super().__init__()
        self.inner = SFA(2)

    def forward(self, x):
        return self.inner(x)


@pytest.mark.parametrize(
    "make, kind",
    [
        (lambda: nn.ModuleList([SFA(2)]), "ModuleList"),
        (lambda: _Wrapper(), "_Wrapper"),
        (lambda: nn.Sequential(Noise(0.1), nn.Sequential(_Wrapper())), "_Wrapper"),
    ],
)
def test_fit_refuses_a_container_it_cannot_order(make, kind):
    model = make()
    with pytest.raises(TypeError, match=f"fit: {kind} is not an nn.Sequential.*fittable SFA"):
        fit(model, X)


def test_nested_sequentials_still_fit():
    model = fit(nn.Sequential(nn.Sequential(Noise(0.1, seed=0), SFA(3)), nn.Sequential(SFA(2))), X)
    assert model[1][0].in_features == 3


# -- arguments checked where they enter ---------------------------------------------------
def test_fit_checks_episode_starts_at_entry():
    model = fit(_small_stack(), X)
    before = _state(model)
    bad = torch.zeros(3, 3, dtype=torch.bool)
    with pytest.raises(ValueError, match=r"fit: episode_starts must have shape \(2, 300\)"):
        fit(model, X, episode_starts=bad)
    with pytest.raises(TypeError, match="fit: episode_starts must be a bool tensor"):
        fit(model, X, episode_starts=torch.zeros(2, 300))
    assert _same(_state(model), before)  # nothing was touched
    with pytest.raises(ValueError, match=r"fit: episode_starts must have shape"):
        fit(model, lambda: iter([(X, bad)]))


@pytest.mark.parametrize("make", [PCA, Whitening, FastICA, SFA])
def test_an_empty_batch_is_refused_clearly(make):
    empty = torch.zeros(0, 10, 4, dtype=torch.float64)
    with pytest.raises(ValueError, match=rf"{make.__name__}: got an empty batch"):
        make(2).fit(empty)
    with pytest.raises(ValueError, match=r"fit: got an empty batch: shape \(0, 10, 4\)"):
        fit(nn.Sequential(make(2)), empty)


@pytest.mark.parametrize(
    "make, owner, name",
    [
        (lambda: PolynomialExpansion(2.5), "PolynomialExpansion", "degree"),
        (lambda: PolynomialExpansion("2"), "PolynomialExpansion", "degree"),
        (lambda: TimeFrames(2.5), "TimeFrames", "frames"),
        (lambda: TimeFrames(2, gap=1.5), "TimeFrames", "gap"),
        (lambda: Noise(std=math.inf), "Noise", "std"),
        (lambda: Noise(std=math.nan), "Noise", "std"),
    ],
)
def test_constructors_refuse_bad_arguments(make, owner, name):
    with pytest.raises(ArgumentError) as err:
        make()
    assert (err.value.owner, err.value.name) == (owner, name)


# -- modes during the fit -----------------------------------------------------------------
def test_modules_not_fitted_by_torch_sfa_run_in_eval_mode():
    x = random_walk(600, 10, seed=1) * 3
    bn = nn.BatchNorm1d(10).double()
    seen = {}
    drop = nn.Dropout(0.0)
    for key, m in (("dropout", drop), ("batchnorm", bn)):
        m.register_forward_pre_hook(lambda m, i, key=key: seen.update({key: m.training}))
    model = fit(nn.Sequential(bn, drop, Noise(0.0), SFA(3)), x)
    assert seen == {"dropout": True, "batchnorm": False}
    assert int(bn.num_batches_tracked) == 0 and torch.equal(bn.running_mean, torch.zeros(10))
    y = model(x)  # eval mode: the SFA sees what it was fitted on
    torch.testing.assert_close(y.var(0, correction=0), torch.ones(3, dtype=torch.float64))


# -- reseeding ----------------------------------------------------------------------------
@pytest.mark.parametrize("streaming", [False, True])
def test_refit_is_a_function_of_config_seed_and_data(streaming):
    data = (lambda: iter([X[:, :150], X[:, 150:]])) if streaming else X
    model = _small_stack(seed=4)
    first = _state(fit(model, data))
    model(X)  # eval forwards in between change nothing
    model.train()(X)  # neither do training-mode draws
    second = _state(fit(model, data))
    fresh = _state(fit(_small_stack(seed=4), data))
    assert _same(first, second) and _same(first, fresh)
    assert not _same(first, _state(fit(_small_stack(seed=5), data)))


def test_noise_reseed_repeats_the_first_draws_only_when_seeded():
    seeded = Noise(1.0, seed=3)
    a = seeded(X)
    assert not torch.equal(seeded(X), a)
    assert torch.equal(seeded.reseed()(X), a)
    g = torch.Generator().manual_seed(0)
    owned = Noise(1.0, generator=g)
    b = owned(X)
    assert not torch.equal(owned.reseed()(X), b)  # the caller's generator carries on


# -- partial states -----------------------------------------------------------------------
def test_partial_state_dict_leaves_the_layer_unfitted():
    fitted = SFA(3).fit(X)
    layer = SFA(3)
    with pytest.raises(RuntimeError, match="fits only part of the layer.*'projection'"):
        layer.load_state_dict({"mean": fitted.mean}, strict=False)
    assert not layer.is_fitted
    with pytest.raises(NotFittedError):
        layer(X)
    layer.load_state_dict(fitted.state_dict())
    torch.testing.assert_close(layer(X), fitted(X))
    same = SFA(3).fit(X)  # a fitted layer may take a new mean alone
    same.load_state_dict({"mean": fitted.mean * 0}, strict=False)
    assert same.is_fitted


def test_buffers_assigned_from_inference_tensors_still_serve_autograd():
    layer = SFA(3).fit(X)
    with torch.inference_mode():
        mean, proj = layer.mean.clone(), layer.projection.clone()
    layer.mean, layer.projection = mean, proj  # inference tensors: no version counter
    expected = SFA(3).fit(X)(X)
    torch.testing.assert_close(layer(X), expected)
    _grad_forward(layer, X)


def test_a_layer_fit_that_stops_early_leaves_the_layer_unfitted():
    layer = SFA(3).fit(X)

    def chunks():
        yield X
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        layer.fit(chunks)
    assert not layer.is_fitted and layer._stats is None
    layer.fit(X)
    with pytest.raises(ValueError, match="episode_starts must have shape"):
        layer.fit(X, torch.zeros(1, 1, dtype=torch.bool))
    assert not layer.is_fitted

"""is_fittable: the one test of what torch_sfa.fit fits, on every layer kind."""

import pytest
import torch
from torch import nn

import torch_sfa
from torch_sfa import (
    PCA,
    SFA,
    FastICA,
    Noise,
    PolynomialExpansion,
    QuadraticExpansion,
    TimeFrames,
    Whitening,
    fit,
    is_fittable,
)

from .conftest import random_walk


class Counter(nn.Module):
    """A fittable module that is no FitLayer: it learns the number of samples it saw."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[str] = []
        self.seen = 0

    def reset(self):
        self.calls.append("reset")
        self.seen = 0
        return self

    def partial_fit(self, chunk, episode_starts=None):
        self.calls.append("partial_fit")
        self.seen += chunk.shape[0]
        return self

    def finalize(self):
        self.calls.append("finalize")
        return self

    def forward(self, x):
        return x


class HalfFittable(nn.Module):
    """partial_fit and finalize without reset: fit must pass data through it."""

    def partial_fit(self, chunk, episode_starts=None):
        raise AssertionError("fit called partial_fit on a module that cannot reset")

    def finalize(self):
        raise AssertionError("fit called finalize on a module that cannot reset")

    def forward(self, x):
        return x


@pytest.mark.parametrize(
    "layer", [SFA(), Whitening(), PCA(), FastICA()], ids=lambda m: type(m).__name__
)
def test_fitted_layers_are_fittable(layer):
    assert is_fittable(layer)


@pytest.mark.parametrize(
    "module",
    [
        Noise(0.1),
        PolynomialExpansion(3),
        QuadraticExpansion(),
        TimeFrames(2),
        nn.Identity(),
        nn.Linear(2, 2),
        nn.Sequential(SFA()),  # a container: its leaves are fitted, not itself
        HalfFittable(),
    ],
    ids=lambda m: type(m).__name__,
)
def test_other_modules_are_not(module):
    assert not is_fittable(module)


def test_objects_that_are_not_modules_are_not_fittable():
    class Duck:
        reset = partial_fit = finalize = staticmethod(lambda *a: None)

    assert not is_fittable(Duck())
    assert not is_fittable(SFA)  # the class, not a layer


def test_exported_from_the_package_and_layers():
    assert torch_sfa.is_fittable is is_fittable
    assert torch_sfa.layers.is_fittable is is_fittable


@pytest.mark.parametrize("streamed", [False, True], ids=["memory", "stream"])
def test_fit_fits_exactly_what_is_fittable(streamed):
    x = random_walk(100, 3, seed=0)
    counter, half = Counter(), HalfFittable()
    data = (lambda: iter([x[:40], x[40:]])) if streamed else [x[:40], x[40:]]
    model = fit(nn.Sequential(half, counter, SFA(2)), data)
    assert counter.calls == ["reset", "partial_fit", "partial_fit", "finalize"]
    assert counter.seen == 100
    assert model[2].is_fitted


def test_fit_resets_statistics_left_by_an_earlier_partial_fit():
    x, other = random_walk(200, 3, seed=1), random_walk(50, 3, seed=2) * 100
    stale = SFA(2).partial_fit(other)
    torch.testing.assert_close(fit(stale, x).projection, SFA(2).fit(x).projection)

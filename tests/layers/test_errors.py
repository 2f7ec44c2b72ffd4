"""Every bad input gets a clear error naming the layer and what was expected."""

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
)

from .conftest import random_walk

FITTABLE = [SFA, Whitening, PCA, FastICA]
NAMES = pytest.mark.parametrize("cls", FITTABLE, ids=lambda c: c.__name__)


@NAMES
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_nan_or_inf(cls, bad):
    x = random_walk(50, 3)
    x[10, 1] = bad
    with pytest.raises(ValueError, match=f"{cls.__name__}.*NaN or inf"):
        cls().fit(x)


@NAMES
def test_one_d_tensor(cls):
    with pytest.raises(ValueError, match=rf"{cls.__name__}.*\(\.\.\., T, D\).*1-D"):
        cls().fit(torch.zeros(10, dtype=torch.float64))


def test_fewer_than_two_time_steps():
    with pytest.raises(ValueError, match=r"SFA.*at least 2 time steps.*\(4, 1, 3\)"):
        SFA().fit(torch.zeros(4, 1, 3))


@NAMES
def test_width_change_between_chunks(cls):
    layer = cls().partial_fit(random_walk(50, 3))
    with pytest.raises(ValueError, match=f"{cls.__name__}.*expected 3.*got 4"):
        layer.partial_fit(random_walk(50, 4))


@NAMES
@pytest.mark.parametrize("data", [[], lambda: iter(())], ids=["list", "stream"])
def test_empty_stream(cls, data):
    with pytest.raises(ValueError, match=f"{cls.__name__}.*empty stream"):
        cls().fit(data)
    with pytest.raises(ValueError, match="fit.*empty stream"):
        fit(nn.Sequential(cls()), data)


def test_finalize_without_data():
    with pytest.raises(ValueError, match="SFA.*no data"):
        SFA().finalize()


@NAMES
@pytest.mark.parametrize("dtype", [torch.int64, torch.uint8, torch.float16])
def test_unsupported_dtype_in_fit_and_forward(cls, dtype):
    x = random_walk(50, 3)
    with pytest.raises(TypeError, match=f"{cls.__name__}.*float32 and float64.*{dtype}"):
        cls().fit(x.to(dtype))
    layer = cls(2).fit(x)
    with pytest.raises(TypeError, match=f"{cls.__name__}.*float32 and float64"):
        layer(x.to(dtype))


@pytest.mark.parametrize("layer", [Noise(0.1), PolynomialExpansion(2), TimeFrames(2)])
def test_stateless_layers_reject_integer_data(layer):
    with pytest.raises(TypeError, match=f"{type(layer).__name__}.*float32/float64"):
        layer(torch.zeros(5, 3, dtype=torch.int64))


@NAMES
def test_wrong_width_in_forward(cls):
    layer = cls(2).fit(random_walk(100, 3))
    with pytest.raises(ValueError, match=rf"{cls.__name__}.*3 features.*\(7, 4\)"):
        layer(torch.zeros(7, 4, dtype=torch.float64))


@NAMES
def test_forward_before_fit(cls):
    with pytest.raises(NotFittedError, match=f"{cls.__name__}.*fit"):
        cls()(torch.zeros(5, 3))
    assert issubclass(NotFittedError, ValueError) and issubclass(NotFittedError, AttributeError)


def test_episode_starts_shape_and_dtype():
    x = random_walk(50, 3)
    with pytest.raises(ValueError, match=r"SFA.*episode_starts.*\(50,\).*\(49,\)"):
        SFA().fit(x, episode_starts=torch.zeros(49, dtype=torch.bool))
    with pytest.raises(TypeError, match="SFA.*episode_starts.*bool"):
        SFA().fit(x, episode_starts=torch.zeros(50))
    with pytest.raises(ValueError, match="SFA.*list of 2"):
        SFA().fit([x, x], episode_starts=torch.zeros(50, dtype=torch.bool))


def test_every_step_an_episode_start():
    with pytest.raises(ValueError, match="SFA.*no time differences"):
        SFA().fit(random_walk(20, 2), episode_starts=torch.ones(20, dtype=torch.bool))


@NAMES
def test_constant_input(cls):
    with pytest.raises(ValueError, match=f"{cls.__name__}.*constant"):
        cls().fit(torch.full((30, 3), 2.0))


def test_bad_data_type_and_chunk_tuple():
    with pytest.raises(TypeError, match="SFA.fit.*data must be"):
        SFA().fit("frames")
    with pytest.raises(ValueError, match="chunk must be"):
        SFA().fit([(random_walk(10, 2), None, None)])
    with pytest.raises(ValueError, match="stream factory.*tuples"):
        fit(SFA(), lambda: iter([random_walk(10, 2)]), episode_starts=torch.zeros(10).bool())


def test_time_axis_change_without_transform_starts():
    class Drop(nn.Module):
        def forward(self, x):
            return x[..., 1:, :]

    x = random_walk(30, 2)
    with pytest.raises(ValueError, match="fit: Drop changed the time axis"):
        fit(nn.Sequential(Drop(), SFA()), x, episode_starts=torch.zeros(30, dtype=torch.bool))


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="SFA.*out_features"):
        SFA(0)
    with pytest.raises(ValueError, match="FastICA.*fun"):
        FastICA(fun="gauss3")
    with pytest.raises(ValueError, match="PolynomialExpansion.*degree"):
        PolynomialExpansion(0)
    with pytest.raises(ValueError, match="Noise.*std"):
        Noise(-1.0)
    with pytest.raises(ValueError, match="TimeFrames"):
        TimeFrames(0)

"""The state_dict format version of the fitted layers, and loading older state dicts."""

import pytest
import torch
from torch import nn

from torch_sfa import PCA, SFA, FastICA, Whitening, fit, sfa_stack

from .conftest import random_walk

LAYERS = [SFA, Whitening, PCA, FastICA]
pytestmark = pytest.mark.filterwarnings("ignore:FastICA.*converge")


def _fitted_stack():
    x = torch.rand(2, 200, 9, dtype=torch.float64)
    return x, fit(sfa_stack(layers=2, out_features=4, seed=0), x)


@pytest.mark.parametrize("cls", LAYERS, ids=lambda c: c.__name__)
def test_fitted_layers_save_version_2(cls):
    sd = cls(2).fit(random_walk(100, 3)).state_dict()
    assert sd._metadata[""]["version"] == 2


def test_stack_saves_version_2_for_its_fitted_layers_only():
    _, stack = _fitted_stack()
    meta = stack.state_dict()._metadata
    assert meta["1"]["version"] == meta["4"]["version"] == 2  # the SFA layers
    assert meta["0"]["version"] == 1  # Noise: nn.Module's default


@pytest.mark.parametrize("old", [None, 1], ids=["no-metadata", "version-1"])
def test_state_dict_of_the_old_format_loads(old):
    x, stack = _fitted_stack()
    sd = stack.state_dict()
    if old is None:
        del sd._metadata  # as written before versions (or by a tool that drops metadata)
    else:
        for meta in sd._metadata.values():
            meta["version"] = old
    fresh = sfa_stack(layers=2, out_features=4)
    fresh.load_state_dict(sd)
    fresh.eval()
    assert torch.equal(fresh(x), stack(x))


def test_old_format_goes_through_the_upgrade_hook(monkeypatch):
    calls = []
    monkeypatch.setattr(
        SFA,
        "_upgrade_state_dict",
        lambda self, sd, prefix, version: calls.append((prefix, version)),
    )
    _, stack = _fitted_stack()
    sd = stack.state_dict()
    sfa_stack(layers=2, out_features=4).load_state_dict(sd)
    assert calls == []  # current format: nothing to upgrade
    del sd._metadata
    sfa_stack(layers=2, out_features=4).load_state_dict(sd)
    assert calls == [("1.", 1), ("4.", 1)]


def test_upgrade_hook_can_rewrite_entries():
    class Renamed(SFA):
        """A later format that calls `delta` `slowness`."""

        _fitted = ("mean", "projection", "slowness")
        _version = 3

        def _upgrade_state_dict(self, sd, prefix, version):
            if version < 3:
                sd[prefix + "slowness"] = sd.pop(prefix + "delta")

    layer = SFA(2).fit(random_walk(100, 3))
    new = nn.Sequential(Renamed(2))
    new.load_state_dict(nn.Sequential(layer).state_dict())
    assert torch.equal(new[0].slowness, layer.delta)


def test_newer_format_is_refused_with_a_clear_error():
    sd = SFA(2).fit(random_walk(100, 3)).state_dict()
    sd._metadata[""]["version"] = 3
    with pytest.raises(ValueError, match="SFA.*format version 3.*up to 2"):
        SFA(2).load_state_dict(sd)

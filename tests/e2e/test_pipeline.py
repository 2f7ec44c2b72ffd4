"""The pieces run() is made of: k selection, standardization, seeds, checkpoint matching,
and the phase functions called with plain arguments (no config)."""

from __future__ import annotations

import pytest
import torch

from torch_sfa.errors import ArgumentError, ConfigError
from torch_sfa.experiment.checkpoint import config_diff
from torch_sfa.experiment.features import PolicyFeatures, standardization
from torch_sfa.experiment.sfa_phase import choose_k, select
from torch_sfa.seeding import derive_seed


def test_choose_k_rules():
    eta = torch.tensor([0.5, 0.9, 1.2, 0.0, 3.0])
    nonconst = torch.tensor([True, True, True, False, True])
    assert choose_k(2, eta, nonconst, 1.0) == 2
    assert choose_k("all", eta, nonconst, 1.0) == 4  # constant columns never count
    assert choose_k("auto", eta, nonconst, 1.0) == 2  # slower than the slowest input
    assert choose_k("auto", eta, nonconst, 0.1) == 1  # at least one
    with pytest.raises(ConfigError, match=r"^features\.k=5"):
        choose_k(5, eta, nonconst, 1.0)


def test_select_slowest_or_first_skips_constants():
    eta = torch.tensor([0.9, 0.0, 0.5, 1.2])
    nonconst = torch.tensor([True, False, True, True])
    assert select(eta, nonconst, 2, "slowest").tolist() == [2, 0]
    assert select(eta, nonconst, 2, "first").tolist() == [0, 2]


def test_policy_features_standardize_and_reseeded_noise():
    y = torch.randn(3, 50, 4) * torch.tensor([1.0, 10.0, 100.0, 0.0]) + 5
    mean, std = standardization(y, True)
    assert std[3] == 1  # a constant column is not blown up
    f = PolicyFeatures(torch.nn.Identity(), torch.tensor([1, 2]), mean[[1, 2]], std[[1, 2]])
    z = f(y.reshape(-1, 4))
    assert torch.allclose(z.mean(0), torch.zeros(2), atol=1e-4)
    assert torch.allclose(z.std(0, correction=0), torch.ones(2), atol=1e-4)
    f.noise_std = 0.1
    draws = []
    for _ in range(2):
        f.generator = torch.Generator().manual_seed(derive_seed(0, "rl-noise", 3))
        draws.append(f(y.reshape(-1, 4)))
    assert torch.equal(draws[0], draws[1]) and not torch.equal(draws[0], z)


def test_derive_seed_is_stable_and_distinct():
    assert derive_seed(0, "rollout", 1) == derive_seed(0, "rollout", 1)
    seeds = {derive_seed(s, t, g) for s in (0, 1) for t in ("a", "b") for g in range(3)}
    assert len(seeds) == 12 and all(0 <= s < 2**31 for s in seeds)


def test_config_diff_ignores_run_only_keys():
    a = {"seed": 0, "device": "cpu", "rl": {"episodes": 6, "runs": 2}, "paths": {"x": 1}}
    b = {"seed": 0, "device": "cuda", "rl": {"episodes": 12, "runs": 3}, "paths": {"x": 2}}
    assert config_diff(a, b) == ["rl.runs"]


@pytest.mark.parametrize("bad", [float("inf"), float("nan"), -0.1, True, "0.1"])
def test_policy_features_refuse_a_bad_noise_std(bad):
    one = torch.ones(1)
    with pytest.raises(ArgumentError) as err:
        PolicyFeatures(torch.nn.Identity(), torch.tensor([0]), one * 0, one, noise_std=bad)
    assert err.value.name == "noise_std"


def test_phases_run_from_plain_arguments():
    """The SFA phase from a notebook: a Task, then collect -> fit -> policy features, with no
    config object; the analysis round-trips through state_dict and keeps only a few frames."""
    from torch_sfa.envs import PongParams
    from torch_sfa.experiment.sfa_phase import (
        SfaAnalysis,
        collect_walk_data,
        fit_policy_features,
        fit_stack,
    )
    from torch_sfa.experiment.spec import Task, Walk
    from torch_sfa.stacks import sfa_stack

    task = Task("pong", PongParams(image_size=5), False, Walk({"rate": 1.0}))
    train = collect_walk_data(task, frames=400, envs=4, seed=0)
    fresh = collect_walk_data(task, frames=400, envs=4, seed=0, tag="analysis")
    assert train.frames.shape == (4, 100, 25) and not torch.equal(train.frames, fresh.frames)
    stack = sfa_stack(layers=2, out_features=8, seed=0)
    seconds = fit_stack(stack, train)
    features, analysis = fit_policy_features(
        stack, train, fresh, names=task.driving_force_names, k=3, sample_frames=4
    )
    assert seconds > 0 and features.out_features == 3 and analysis.k == 3
    assert analysis.sample_frames.shape == (4, 25)
    assert analysis.sample_frames.untyped_storage().nbytes() == 4 * 25 * 4  # a copy, not a view
    again = SfaAnalysis.from_state_dict(analysis.state_dict())
    assert again.to_json() == analysis.to_json()
    assert set(analysis.correlation) == set(task.driving_force_names)

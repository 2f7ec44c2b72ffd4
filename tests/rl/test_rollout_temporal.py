"""Rollouts with temporal features: each episode's differences / reservoir state start at
the reset and stay with its row while other episodes finish."""

from __future__ import annotations

import itertools

import pytest
import torch
from rl_tiny_env import TinyEnv

import torch_sfa
from torch_sfa.experiment.features import PolicyFeatures
from torch_sfa.rl import rollout


def _record(env: TinyEnv, features, params: torch.Tensor, steps: int) -> list[torch.Tensor]:
    """The driving force of every episode at every step it was active, as a (T_i, 2) list."""
    seen: list[list[torch.Tensor]] = [[] for _ in range(env.num_envs)]
    inner = env.step

    def step(action, active=None):
        for i in range(env.num_envs):
            if active is None or active[i]:
                seen[i].append(env.driving_force[i].clone())
        return inner(action, active)

    env.step = step
    rollout(env, features, params, steps, source="driving_force")
    return [torch.stack(s) for s in seen]


def _velocity_sfa() -> torch.nn.Module:
    """DifferenceSFA(2, keep=2) fitted on random walks of a 2-d state."""
    g = torch.Generator().manual_seed(0)
    walks = torch.randn(4, 200, 2, generator=g).cumsum(1)
    return torch_sfa.fit(torch_sfa.DifferenceSFA(2, keep=2, clip=False), walks)


@pytest.mark.parametrize("kind", ["deltas", "velocities"])
def test_policy_features_with_temporal_inputs_match_the_sequence_forward(kind):
    lengths = torch.tensor([3, 7, 5, 7])
    env = TinyEnv(lengths, torch.tensor([0.1, -0.5, 0.3, 0.9]))
    if kind == "deltas":
        stack = torch.nn.Sequential(
            torch_sfa.layers.temporal.FirstFeatures(2), torch_sfa.Difference()
        )
    else:  # features.velocities: the state, then the slow features of its differences
        stack = torch.nn.Sequential(_velocity_sfa())
    mean = torch.tensor([0.1, 1.0, 0.0, 0.5])
    std = torch.tensor([2.0, 3.0, 0.5, 0.25])
    feats = PolicyFeatures(stack, torch.arange(4), mean, std)
    got: list[list[torch.Tensor]] = [[] for _ in range(4)]
    rows_seen: list[torch.Tensor] = []
    step = feats.step

    def spy(x, rows=None):
        out = step(x, rows)
        ids = torch.arange(4) if rows is None else rows
        rows_seen.append(ids)
        for j, i in enumerate(ids.tolist()):
            got[i].append(out[j])
        return out

    feats.step = spy
    params = torch.tensor([0.3, -0.2, 0.5, 0.1, 0.0]).expand(1, 4, 5).contiguous()
    df = _record(env, feats, params, 10)
    assert any(len(r) < 4 for r in rows_seen)  # some episodes finished early
    for i in range(4):
        expected = feats(df[i].unsqueeze(0)).squeeze(0)  # the whole episode at once
        assert torch.allclose(torch.stack(got[i]), expected, atol=1e-6)
        if kind == "deltas":  # d = 0 at reset
            assert torch.allclose(torch.stack(got[i])[0, 2:], -mean[2:] / std[2:])


def test_a_bare_module_with_a_reservoir_steps_per_episode():
    """An nn.Module holding an EchoState: the returns equal a replay of each episode alone
    in which every action is computed from the reservoir run over the episode so far."""
    lengths, starts = torch.tensor([2, 6, 4]), torch.tensor([0.2, -0.4, 0.7])
    esn = torch_sfa.EchoState(8, seed=0, bias_scaling=0.5).fit(torch.randn(2, 20, 2))
    stack = torch.nn.Sequential(esn, torch.nn.Identity())
    params = torch.randn(1, 3, 9, generator=torch.Generator().manual_seed(0))
    result = rollout(TinyEnv(lengths, starts), stack, params, 10, source="driving_force")
    for i in range(3):
        env = TinyEnv(lengths[i : i + 1], starts[i : i + 1])
        env.reset()
        history, total, done = [], 0.0, False
        while not done:
            history.append(env.driving_force[0])
            h = esn(torch.stack(history).unsqueeze(0))[0, -1]
            action = (params[0, i, :8] * h).sum() + params[0, i, 8]
            _, reward, term, trunc, _ = env.step(action.reshape(1))
            total += float(reward[0])
            done = bool(term[0] | trunc[0])
        assert abs(float(result.returns[0, i]) - total) < 1e-4


@pytest.mark.parametrize("kind", ["deltas", "velocities"])
def test_policy_features_given_episode_starts_equal_each_episode_alone(kind):
    """``PolicyFeatures(x, episode_starts)`` on a sequence of several episodes equals the
    forward of each episode on its own (differences restart at every start), and without
    the starts the first step after a start differs."""
    if kind == "deltas":
        stack = torch.nn.Sequential(
            torch_sfa.layers.temporal.FirstFeatures(2), torch_sfa.Difference()
        )
    else:
        stack = torch.nn.Sequential(_velocity_sfa())
    feats = PolicyFeatures(stack, torch.arange(4), torch.zeros(4), torch.ones(4))
    x = torch.randn(2, 12, 2, generator=torch.Generator().manual_seed(1)).cumsum(1)
    starts = torch.zeros(2, 12, dtype=torch.bool)
    starts[:, 0] = True
    starts[0, 5] = starts[1, 3] = starts[1, 9] = True
    got = feats(x, starts)
    for b in range(2):
        cuts = [*torch.nonzero(starts[b]).flatten().tolist(), 12]
        for a, e in itertools.pairwise(cuts):
            alone = feats(x[b : b + 1, a:e])[0]
            assert torch.allclose(got[b, a:e], alone, atol=1e-6)
    assert not torch.allclose(feats(x)[0, 5], got[0, 5])

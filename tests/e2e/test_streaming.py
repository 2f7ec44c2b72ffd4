"""The streamed SFA phase: a deterministic, bounded walk stream, the same analysis as in
memory, the same run metrics for a one-chunk stream, and the new keys' checks."""

from __future__ import annotations

import math

import pytest
import torch
from omegaconf import open_dict

from torch_sfa.errors import ConfigError
from torch_sfa.experiment import build, run
from torch_sfa.experiment.sfa_phase import (
    experiment_policy_features,
    experiment_streams,
    experiment_walk_data,
    experiment_walk_stream,
    fit_stack,
    make_stack,
)
from torch_sfa.experiment.walk_stream import MIB, MIN_BLOCK_STEPS, WalkChunk, plan_chunks

from .conftest import compose_cfg, tiny_cfg

#: metrics.json keys that measure time or the machine, not the result
TIMING = {"fit_seconds", "sfa_seconds", "rl_seconds", "env_steps_per_s", "torch_threads"}
PIXELS = 25  # the tiny task: 5x5 Pong


def _exp(tmp_path, *extra):
    return build(tiny_cfg(tmp_path / "job", *extra))


def _mb(frames: int, dim: int = PIXELS) -> str:
    """``collect.chunk_mb`` holding ``frames`` float32 frames of ``dim`` pixels."""
    return f"collect.chunk_mb={frames * 4 * dim / MIB!r}"


@pytest.mark.parametrize(
    "envs,steps,dim,frames",
    [(64, 1500, 40000, 1048), (64, 1500, 10000, 4194), (6, 100, 25, 40), (7, 333, 100, 5000)]
    + [(64, 1500, 40000, 3), (4, 100, 25, 10**7), (3, 2, 25, 1)],
)
def test_plan_covers_the_walk_within_the_budget(envs, steps, dim, frames):
    plan = plan_chunks(envs, steps, dim, frames * 4 * dim / MIB)
    assert sum(plan.groups) == envs and sum(plan.blocks) == steps
    assert plan.group_envs * plan.block_steps <= max(frames, min(steps, MIN_BLOCK_STEPS))
    assert min(plan.blocks) >= min(steps, MIN_BLOCK_STEPS // 2)
    assert max(plan.groups) - min(plan.groups) <= 1 and max(plan.blocks) - min(plan.blocks) <= 1
    if frames >= envs * steps:
        assert plan.chunks == 1


def test_plan_at_200x200_loses_under_half_a_percent():
    plan = plan_chunks(64, 1500, 40000, 160.0)  # the defaults at 200x200
    assert plan.group_envs * plan.block_steps * 40000 * 4 <= 160 * MIB
    assert 1 / min(plan.blocks) < 0.005 and plan.group_envs >= 2


def test_stream_is_deterministic_and_bounded(tmp_path):
    exp = _exp(tmp_path, "collect.frames=600", "collect.envs=6", _mb(40))
    stream = experiment_walk_stream(exp)
    first, second = list(stream()), list(stream())
    assert len(first) == len(second) == stream.plan.chunks > 6
    for a, b in zip(first, second, strict=True):
        assert (a.group, a.t0) == (b.group, b.t0)
        for name in ("frames", "driving_force", "starts"):
            assert torch.equal(getattr(a, name), getattr(b, name)), name
    for c in first:
        g, s, d = c.frames.shape
        assert d == PIXELS and c.frames.dtype == torch.float32 and g * s <= 40
        assert c.starts.shape == (g, s) and c.driving_force.shape[:2] == (g, s)
        assert c.inputs is c.frames and c.continued == (c.t0 > 0)
        if c.t0 == 0:
            assert c.starts[:, 0].all()
    assert sum(c.starts.numel() for c in first) == stream.frames_collected == 600
    assert not torch.equal(first[0].frames, next(c for c in first if c.group == 1).frames)


def test_one_group_is_collect_walk_data(tmp_path):
    exp = _exp(tmp_path, "collect.frames=1200", _mb(1024))
    chunks = list(experiment_walk_stream(exp)())
    assert [c.t0 for c in chunks] == [0, 150] and {c.group for c in chunks} == {0}
    data = experiment_walk_data(exp)
    for name in ("frames", "driving_force", "starts"):
        assert torch.equal(torch.cat([getattr(c, name) for c in chunks], 1), getattr(data, name))


@pytest.mark.parametrize("time_frame", [False, True])
def test_any_chunking_is_collect_walk_data(tmp_path, time_frame):
    """Without a time frame the stream re-renders one recorded walk, so every chunking is
    collect_walk_data's data; with one, each group is its own seeded walk."""
    extra = ("collect.frames=1200", "collect.envs=6", _mb(40), f"task.time_frame={time_frame}")
    exp = _exp(tmp_path, *extra)
    chunks = list(experiment_walk_stream(exp)())
    assert len({c.group for c in chunks}) > 1
    rows = []
    for g in sorted({c.group for c in chunks}):
        mine = [c for c in chunks if c.group == g]
        rows.append(torch.cat([c.frames for c in mine], 1))
    data = experiment_walk_data(exp)
    assert torch.equal(torch.cat(rows, 0), data.frames) != time_frame


def _cut(data, cuts):
    """A stream of ``data`` (one group) cut in time at ``cuts``."""
    edges = [0, *cuts, data.frames.shape[1]]

    def chunks():
        for a, b in zip(edges, edges[1:], strict=False):
            sl = (slice(None), slice(a, b))
            yield WalkChunk(
                data.frames[sl], data.driving_force[sl], data.starts[sl], "frames", 0, a
            )

    return chunks


def _analyses(tmp_path, cuts, *extra):
    """The in-memory and the streamed analysis of one fitted stack on the same data."""
    exp = _exp(tmp_path, *extra)
    train, fresh = experiment_walk_data(exp), experiment_walk_data(exp, "analysis")
    stack = make_stack(exp)
    fit_stack(stack, train)
    mem = experiment_policy_features(exp, stack, train, fresh)
    streamed = experiment_policy_features(exp, stack, _cut(train, cuts), _cut(fresh, cuts))
    return mem, streamed, train


def _same_choice(mem, streamed):
    (fm, am), (fs, ast) = mem, streamed
    assert (am.k, am.selected, am.num_features) == (ast.k, ast.selected, ast.num_features)
    assert torch.equal(am.input_nonconst, ast.input_nonconst)
    assert am.frames_collected == ast.frames_collected
    for name, c in am.correlation.items():
        assert c["feature"] == ast.correlation[name]["feature"], name
        assert c["corr"] == pytest.approx(ast.correlation[name]["corr"], rel=1e-5, abs=1e-6)
    torch.testing.assert_close(fs.mean, fm.mean, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(fs.std, fm.std, rtol=1e-5, atol=0)
    assert torch.equal(fs.index, fm.index)


def test_streamed_analysis_of_one_chunk_is_the_in_memory_one(tmp_path):
    mem, streamed, _ = _analyses(tmp_path, [])
    _same_choice(mem, streamed)
    am, ast = mem[1], streamed[1]
    for name in ("eta_pixels", "eta_inputs", "eta_features"):
        torch.testing.assert_close(getattr(ast, name), getattr(am, name), rtol=1e-5, atol=0)
    assert ast.eta_driving_force == pytest.approx(am.eta_driving_force, rel=1e-5)
    assert ast.eta_input_min == pytest.approx(am.eta_input_min, rel=1e-5)
    assert torch.equal(ast.sample_frames, am.sample_frames)


def test_streamed_analysis_in_time_blocks(tmp_path):
    """Cut at 20 and 60 of 100 steps: eta misses 2 of 99 differences per sequence; the
    moments, correlations and the sample frames (across the first cut) are unchanged."""
    mem, streamed, train = _analyses(tmp_path, [20, 60], "logging.frames=30")
    _same_choice(mem, streamed)
    am, ast = mem[1], streamed[1]
    torch.testing.assert_close(ast.eta_features, am.eta_features, rtol=0.05, atol=0)
    assert torch.equal(ast.sample_frames, train.frames[0, :30])


def _metrics(tmp_path, name, *extra):
    metrics = run(tiny_cfg(tmp_path / name, *extra))
    return {k: v for k, v in metrics.items() if k not in TIMING}


def test_run_streamed_in_one_chunk_is_the_in_memory_run(tmp_path):
    memory = _metrics(tmp_path, "memory", "collect.stream=false")
    streamed = _metrics(tmp_path, "streamed", "collect.stream=true")
    assert streamed == memory


def test_run_streamed_in_time_blocks_is_close(tmp_path):
    """One group in two blocks of 150 steps: the same frames, 1 of 299 differences per
    sequence lost in the fit and the analysis."""
    common = ("collect.frames=1200", _mb(1024))
    memory = _metrics(tmp_path, "memory", "collect.stream=false", *common)
    streamed = _metrics(tmp_path, "streamed", "collect.stream=true", *common)
    for key in ("k", "num_features", "episodes", "runs"):
        assert streamed[key] == memory[key], key
    assert streamed["eta_driving_force"] == pytest.approx(memory["eta_driving_force"], rel=0.01)
    assert streamed["eta_input_min"] == pytest.approx(memory["eta_input_min"], rel=0.01)
    assert streamed["eta_features"] == pytest.approx(memory["eta_features"], rel=0.05)
    assert all(math.isfinite(v) for v in streamed["reward_curve"])


def test_auto_streams_only_large_walks(tmp_path):
    assert not experiment_streams(_exp(tmp_path))
    assert experiment_streams(_exp(tmp_path, "collect.stream=true"))
    big = ["collect.frames=96000", "collect.envs=64", "analysis.frames=32000"]
    assert experiment_streams(_exp(tmp_path, "task.image_size=200", *big))
    assert not experiment_streams(_exp(tmp_path, "task.image_size=50", *big))
    assert not experiment_streams(_exp(tmp_path, "task.image_size=200", "collect.stream=false"))


@pytest.mark.parametrize(
    "override,key",
    [
        ("collect.stream=maybe", "collect.stream"),
        ("collect.stream=1", "collect.stream"),
        ("collect.chunk_mb=0", "collect.chunk_mb"),
        ("collect.chunk_mb=-5", "collect.chunk_mb"),
        ("collect.chunk_mb=inf", "collect.chunk_mb"),
    ],
)
def test_bad_stream_settings_name_the_key(override, key):
    cfg = compose_cfg(["experiment=smoke", override])
    with open_dict(cfg):
        cfg.paths.output_dir = "unused"
    with pytest.raises(ConfigError) as err:
        build(cfg)
    assert err.value.key == key and str(err.value).startswith(key + "=")


def test_stream_setting_spellings(tmp_path):
    for value, want in (("auto", "auto"), ("true", True), ("'false'", False), ("'TRUE'", True)):
        assert _exp(tmp_path, f"collect.stream={value}").collect.stream == want

"""hsfa_plan / hsfa_stack: the levels for each image size, the network's shapes, seeds and
errors, and the whole system through the config (``features=hsfa``)."""

from __future__ import annotations

import pytest
import torch

import torch_sfa as ts
from torch_sfa.errors import ArgumentError
from torch_sfa.hsfa import hsfa_plan


@pytest.mark.parametrize(("size", "levels"), [(10, 1), (20, 1), (50, 2), (100, 3), (200, 3)])
def test_plan_levels_grow_with_log_size(size, levels):
    plan = hsfa_plan((size, size))
    assert len(plan) == levels
    assert max(plan[-1].out_grid[:2]) <= 4
    for below, above in zip(plan, plan[1:], strict=False):
        assert above.in_grid == below.out_grid  # each level reads the grid below
    assert plan[0].in_grid == (size, size, 1)


def test_level_one_fields_scale_with_the_image():
    from torch_sfa.hsfa import default_field

    assert default_field((50, 50)) == (10, 5)  # at least 10 pixels
    assert default_field((200, 200)) == (20, 10)  # a tenth of the side
    assert default_field((160, 210, 3)) == (20, 10)  # 16 at 8 does not tile 210; 20 at 10 does
    assert default_field((84, 84)) == (12, 6)  # Atari frames: 10 at 5 would not tile
    assert default_field((23, 23)) == (10, 5)  # nothing up to 1.5x tiles: the first choice
    plan = hsfa_plan((200, 200))
    assert (plan[0].field, plan[0].stride) == ((20, 20), 10)
    assert plan[0].out_grid[:2] == (19, 19)  # from there on the 100x100 plan
    assert hsfa_plan((200, 200), field=10)[0].stride == 5  # a given field: half of it


def test_cuts_clip_every_sfa_output_but_the_last():
    stack = ts.hsfa_stack((50, 50), seed=0)
    kinds = [type(m) for m in stack]
    cuts = [i for i, k in enumerate(kinds) if k is torch.nn.Hardtanh]
    sfas = [i for i, k in enumerate(kinds) if k in (ts.SFA, ts.FieldSFA)]
    assert [i + 1 for i in sfas[:-1]] == cuts  # right after each SFA but the last
    assert all(stack[i].max_val == 4.0 and stack[i].min_val == -4.0 for i in cuts)
    for off in (None, float("inf")):
        assert torch.nn.Hardtanh not in map(type, ts.hsfa_stack((50, 50), cutoff=off))


def test_plan_features_per_level_and_rectangles():
    plan = hsfa_plan((160, 210, 3), features=[[4, 6], [8, 12]])
    assert [(lv.reduce, lv.out) for lv in plan] == [(4, 6)] + [(8, 12)] * (len(plan) - 1)
    assert plan[0].in_grid == (160, 210, 3)
    assert plan[1].in_grid[2] == 6


def small_pong(size: int, frames: int = 2000, envs: int = 8):
    from torch_sfa.envs import Pong, collect

    env = Pong(num_envs=envs, image_size=size, seed=0)
    return collect(env, frames // envs, seed=0)


def test_stack_shapes_seeds_and_single_frames():
    data = small_pong(20)
    a = ts.fit(ts.hsfa_stack((20, 20), seed=3, field=6, stride=3, top_layers=2), data.frames)
    b = ts.fit(ts.hsfa_stack((20, 20), seed=3, field=6, stride=3, top_layers=2), data.frames)
    with torch.no_grad():
        y = a(data.frames)
        assert y.shape == (8, 250, 32)
        assert torch.equal(y, b(data.frames))  # same seed, same fit
        frames = data.frames[:, 7]  # (B, D): one frame per env, as a rollout feeds them
        torch.testing.assert_close(a(frames), y[:, 7], rtol=1e-4, atol=1e-4)
    eta = ts.slowness(y, episode_starts=data.episode_starts)[1]
    assert float(eta[:4].mean()) < float(eta[-4:].mean())  # slowest first


def test_separate_weights_and_time_frames():
    data = small_pong(12, frames=1200)
    stack = ts.hsfa_stack((12, 12), seed=0, field=6, stride=3, weights="separate", out_features=8)
    assert any(isinstance(m, ts.FieldSFA) for m in stack)
    assert ts.fit(stack, data.frames)(data.frames).shape == (8, 150, 8)
    pair = torch.cat([data.frames[:, :-1], data.frames[:, 1:]], -1)  # (2, H, W) time frames
    tf = ts.hsfa_stack((2, 12, 12), seed=0, field=6, stride=3, channels_first=True)
    assert ts.fit(tf, pair)(pair).shape == (8, 149, 32)


def test_pooled_fields_are_plain_sfas_on_the_pooled_fields():
    """weights="pooled" (the default): MDP's CloneLayer network; its first field SFA is an
    SFA fitted on the switchboard's fields taken as independent sequences (their
    statistics pooled)."""
    data = small_pong(12, frames=1200)
    stack = ts.hsfa_stack((12, 12), seed=0, field=6, stride=3, matmul_dtype="float64")
    assert not any(isinstance(m, ts.FieldSFA) for m in stack)
    ts.fit(stack, data.frames.double(), episode_starts=data.episode_starts)
    fields = stack[1](data.frames.double())  # (B, P, T, 36)
    starts = data.episode_starts[:, None].expand(-1, fields.shape[1], -1)
    ref = ts.fit(ts.SFA(stack[2].out_features, clip=True), fields, episode_starts=starts)
    torch.testing.assert_close(stack[2].projection, ref.projection)
    torch.testing.assert_close(stack[2].delta, ref.delta)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"weights": "shared"}, "weights"),
        ({"weights": True}, "weights"),
        ({"features": [[8]]}, "features"),
        ({"features": []}, "features"),
        ({"field": 0}, "field"),
        ({"top_layers": 0}, "top_layers"),
        ({"matmul_dtype": "float16"}, "matmul_dtype"),
        ({"input_noise_std": -1.0}, "input_noise_std"),
        ({"channels_first": True}, "image_shape"),
        ({"cutoff": 0.0}, "cutoff"),
        ({"cutoff": -1.0}, "cutoff"),
        ({"top_noise_std": -0.1}, "top_noise_std"),
        ({"top_lags": [1]}, "top_lags"),
        ({"top_lags": [10], "top_lag_outputs": 1}, "top_lag_outputs"),
        ({"top_lag_outputs": 8}, "top_lag_outputs"),
    ],
)
def test_argument_errors_name_the_argument(kwargs, name):
    with pytest.raises(ArgumentError) as err:
        ts.hsfa_stack((20, 20), **kwargs)
    assert err.value.owner == "hsfa_stack" and err.value.name == name


def test_top_lags_reach_only_the_last_sfa():
    stack = ts.hsfa_stack((50, 50), top_lags=[40, 10, 20], top_lag_outputs=8)
    sfas = [m for m in stack if isinstance(m, ts.SFA)]
    assert [m.lags for m in sfas[:-1]] == [()] * (len(sfas) - 1)
    last = sfas[-1]
    assert (last.lags, last.lag_outputs) == ((10, 20, 40), 8)
    assert last is stack[-1] and last.clip and last.matmul_dtype == torch.float64
    assert last.out_features == 32
    assert all(m.lags == () for m in ts.hsfa_stack((50, 50)) if isinstance(m, ts.SFA))


def test_config_builds_hsfa_from_the_task_frame_shape():
    from results.pipeline import experiment

    from torch_sfa.errors import ConfigError
    from torch_sfa.experiment.sfa_phase import make_stack

    exp = experiment("task=pong", "task.image_size=30", "features=hsfa")
    stack = make_stack(exp)
    assert isinstance(stack[1], ts.Switchboard) and stack[1].in_grid == (30, 30, 1)
    exp = experiment("task=pong", "task.image_size=30", "task.time_frame=true", "features=hsfa")
    assert make_stack(exp)[1].channels_first
    top = make_stack(experiment("task=pong", "task.image_size=30", "features=hsfa_lags"))[-1]
    assert (top.lags, top.lag_outputs) == ((10, 20, 40), 8)  # the tie-break among the policy's 8
    with pytest.raises(ConfigError, match="features.source"):
        experiment("task=pong", "features=hsfa", "features.source=driving_force")
    with pytest.raises(ConfigError, match="features.stack.features"):
        experiment("task=pong", "features=hsfa", "features.stack.features=[[8]]")
    with pytest.raises(ConfigError, match="features.stack.top_lag_outputs"):
        experiment("task=pong", "features=hsfa", "features.stack.top_lag_outputs=4")


#: a little noise keeps the small test fits well conditioned (float32 comparisons)
NOISY = {"input_noise_std": 0.01, "noise_std": 0.01}


def test_fused_forward_equals_layer_by_layer():
    """HierarchicalSFA's forward (switchboard + SFA as one strided convolution) gives what
    the layers give one by one, with autograd, and falls back where it cannot fuse."""
    data = small_pong(20, frames=1600)
    settings = {"seed": 1, "field": 4, "stride": 2, "top_layers": 2, "matmul_dtype": "float64"}
    stack = ts.fit(ts.hsfa_stack((20, 20), **settings, **NOISY), data.frames)
    assert all(m.regular for m in stack if isinstance(m, ts.Switchboard))
    plain = torch.nn.Sequential(*stack)  # the same layers, no fusion
    with torch.no_grad():
        torch.testing.assert_close(stack(data.frames), plain(data.frames), rtol=0, atol=5e-4)
        x64 = data.frames.double()
        torch.testing.assert_close(stack(x64), plain(x64), rtol=1e-9, atol=1e-9)
    x = data.frames[:2, :5].clone().requires_grad_(True)
    stack(x).sum().backward()
    assert x.grad is not None and float(x.grad.abs().sum()) > 0
    irregular = ts.fit(
        ts.hsfa_stack((20, 20), seed=1, field=6, stride=4, top_layers=2, **NOISY), data.frames
    )
    assert not irregular[1].regular  # (20 - 6) % 4 != 0: the gather path
    with torch.no_grad():
        plain = torch.nn.Sequential(*irregular)(data.frames)
        torch.testing.assert_close(irregular(data.frames), plain, rtol=0, atol=5e-4)


def test_eval_blocks_of_frames_give_one_pass(monkeypatch):
    data = small_pong(20, frames=800)
    stack = ts.fit(ts.hsfa_stack((20, 20), seed=0, field=4, stride=2, top_layers=2), data.frames)
    with torch.no_grad():
        whole = stack(data.frames)
        monkeypatch.setattr(stack, "block_values", 37 * 400)  # blocks of 37 frames
        torch.testing.assert_close(stack(data.frames), whole, rtol=0, atol=1e-5)


def test_hsfa_large_preset_sets_the_walk_and_takes_the_size():
    from results.pipeline import experiment

    from torch_sfa.experiment.sfa_phase import make_stack

    exp = experiment("experiment=hsfa_large")
    assert exp.features.name == "hsfa" and exp.task.walk.aimed["aim_prob"] == 0.3
    assert make_stack(exp)[1].in_grid == (100, 100, 1)
    exp = experiment("experiment=hsfa_large", "task.image_size=200")
    assert make_stack(exp)[1].in_grid == (200, 200, 1)

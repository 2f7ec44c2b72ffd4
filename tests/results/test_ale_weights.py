"""benchmarks/results_ale_weights.py: the pixel map of a linear policy on linear features,
checked on known affine and non-affine maps, on an additive value with known terms, and on
a real train.py run on the emulator."""

import subprocess
import sys

import pytest
import torch
from PIL import Image

from .test_scripts import ROOT, _script


def test_affine_map_recovers_a_linear_layer_and_refuses_a_curved_one():
    weights = _script("results_ale_weights")
    gen = torch.Generator().manual_seed(0)
    layer = torch.nn.Linear(12, 3).eval()
    frames = torch.rand(50, 12, generator=gen)
    w, b = weights.affine_map(layer, frames)
    assert torch.allclose(w, layer.weight.detach().double().T, atol=1e-12)
    assert torch.allclose(b, layer.bias.detach().double(), atol=1e-12)
    curved = torch.nn.Sequential(layer, torch.nn.Softplus()).eval()
    with pytest.raises(SystemExit, match="not affine in the pixels"):
        weights.affine_map(curved, frames)


def test_read_splits_an_additive_value_into_its_objects_terms():
    """value = 0.2 paddle - 0.1 ball y: R^2 near 1 (the step functions of 24 bins), the
    slopes back within 2%, and no share for the ball's x or the opponent."""
    weights = _script("results_ale_weights")
    gen = torch.Generator().manual_seed(1)
    n = 20000
    force = torch.rand(n, 5, generator=gen, dtype=torch.float64) * 150 + 20
    force[:, 4] = (torch.rand(n, generator=gen) > 0.3).double()  # ball in play
    play = force[:, 4] > 0
    ball_y = torch.where(play, force[:, 1], 0.0)
    force[:, 1] = ball_y
    value = 0.2 * force[:, 2] - 0.1 * ball_y
    p = weights.read(value, force, bins=24)
    assert p.r2 > 0.995
    assert p.paddle_slope == pytest.approx(0.2, rel=0.02)
    assert p.ball_slopes[0] == pytest.approx(0.0, abs=0.002)
    assert p.ball_slopes[1] == pytest.approx(-0.1, rel=0.02)
    assert abs(p.opponent_slope) < 0.002 and p.shares[2] < 0.001
    paddle_share = (0.2 * force[:, 2]).var(correction=0) / value.var(correction=0)
    assert p.shares[1] == pytest.approx(float(paddle_share), rel=0.02)


def test_colour_is_red_up_blue_down_white_at_zero():
    weights = _script("results_ale_weights")
    m = torch.zeros(2, 3, 3)
    m[0, 0, 0], m[0, 1, 1], m[1, 2, 2] = 2.0, -1.0, -4.0
    img = weights.colour(m, scale=2, gap=1)
    assert img.size == (2 * 3 * 2 + 1, 3 * 2)
    px = img.load()
    assert px[0, 0] == (255, 0, 0)  # the largest positive weight
    assert px[2, 2] == (128, 128, 255)  # half of it, negative: light blue
    assert px[5, 5] == (255, 255, 255)
    assert px[7 + 4, 4] == (0, 0, 255)  # map 1's largest |weight|, negative


def test_maps_of_a_train_py_run_on_the_emulator(tmp_path):
    """A tiny features=sfa_linear run: the maps of both searches' final policies, each
    policy's value read back as an additive sum; a quadratic stack is refused."""
    pytest.importorskip("ale_py", reason='needs the atari extra: pip install -e ".[atari]"')
    tiny = ["experiment=smoke", "task=ale_pong", "task.image_size=10", "rl.max_steps=20"]
    tiny += ["collect.frames=480", "analysis.frames=480", "logging.figures=false"]
    runs = {}
    for features, layers in (("sfa_linear", 1), ("sfa", 2)):
        runs[features] = tmp_path / features
        cmd = [sys.executable, "train.py", *tiny, f"features={features}"]
        cmd += [f"features.stack.layers={layers}", "features.stack.out_features=8"]
        cmd += [f"hydra.run.dir={runs[features]}"]
        cmd += [f"paths.outputs={tmp_path}"]
        subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    png = tmp_path / "maps.png"
    script = [sys.executable, "benchmarks/results_ale_weights.py", str(runs["sfa_linear"])]
    script += ["--bins", "4", "--png", str(png)]
    out = subprocess.run(script, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    rows = [line for line in out.splitlines() if line.startswith("| sfa_linear |")]
    assert len(rows) == 2
    assert Image.open(png).size == (2 * 10 * 8 + 2, 10 * 8)
    curved = subprocess.run(
        [*script[:2], str(runs["sfa"])], cwd=ROOT, capture_output=True, text=True
    )
    assert curved.returncode != 0 and "not affine in the pixels" in curved.stderr


def test_bad_arguments_are_refused_before_any_work(tmp_path):
    weights = _script("results_ale_weights")
    with pytest.raises(SystemExit, match="--bins must be >= 2"):
        weights.main([str(tmp_path), "--bins", "1"])
    with pytest.raises(SystemExit, match=f"results_ale_weights: {tmp_path}"):
        weights.main([str(tmp_path)])  # no run there
    (tmp_path / ".hydra").mkdir()
    hydra = tmp_path / ".hydra" / "overrides.yaml"
    hydra.write_text("- task=pong\n")
    with pytest.raises(SystemExit, match="task.name='pong': must be ale_pong"):
        weights.main([str(tmp_path)])
    hydra.write_text("- task=ale_pong\n- features=driving_force\n")
    with pytest.raises(SystemExit, match="features.source='driving_force': must be frames"):
        weights.main([str(tmp_path)])

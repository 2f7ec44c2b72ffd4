"""What a linear policy on linear features reads in the ALE Pong frame: its weight on every
pixel, and how much of its value comes from each object.

    python benchmarks/results_ale_weights.py outputs/runs/<a task=ale_pong run> ... \\
        --png docs/figures/ale_policy_weights.png

With features that are affine in the pixels (``features=sfa_linear``, ``pca``), the policy's
value ``w . features + b`` is one weight per pixel plus a constant: the map. The map is
read off the restored features (``checkpoint.pt``, ``weights_only``) by evaluating them on
the zero frame and on each one-pixel frame, and checked against their output on the run's
held-out walk frames (a run whose features are not affine is refused). ALE Pong's ball and
paddles never overlap, so on a frame the value is a sum of one term per object: a function
of the ball's position, one of the paddle's height and one of the opponent's. Per run the
script fits that sum on the held-out walk (the frames of ``results_ale_pong``'s in-play
correlations, out of play too) with each term a step function of its object's RAM
position (``--bins`` quantile bins per coordinate; the ball's out-of-play frames a bin of
their own) and prints:

- R^2 of the additive fit (near 1 when the value is such a sum);
- each term's share of the value's variance on these frames (the terms are correlated, the
  opponent following the ball, so the shares need not add up to 1);
- the least-squares slope of each term on its own coordinates, in actions per RAM pixel
  (up is positive): the ball term on ball x and ball y (in play), the paddle's on its
  height, the opponent's on its height.

``--png`` writes the maps of all the runs' final policies (FEM centers) side by side, red
positive (up), blue negative, each scaled to its largest |weight|.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path
from typing import Any, NamedTuple

import torch
from PIL import Image
from torch import Tensor

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))

from results_ale_pong import COLUMNS, checked_run, final_policies  # noqa: E402

from torch_sfa.experiment.sfa_phase import experiment_walk_data  # noqa: E402

TERMS = ("ball", "paddle", "opponent")
AFFINE_TOLERANCE = 1e-6  # of the features' spread, in float64


class Reading(NamedTuple):
    """What `read` reports for one policy."""

    r2: float
    shares: tuple[float, float, float]  # of the value's variance: ball, paddle, opponent
    ball_slopes: tuple[float, float]  # on ball x, ball y (in play)
    paddle_slope: float
    opponent_slope: float


def affine_map(features: torch.nn.Module, frames: Tensor) -> tuple[Tensor, Tensor]:
    """``(weights (D, k), offset (k,))`` with ``features(x) == offset + x @ weights``,
    read off the zero frame and the one-pixel frames, checked on ``frames`` (N, D); in
    float64 (a copy of ``features``), since the float32 products of pixel-space SFA
    projections cancel to about 1e-3 of the features' spread.

    Raises:
        SystemExit: the features are not affine in the pixels on ``frames``.
    """
    d = frames.shape[-1]
    features, frames = copy.deepcopy(features).double(), frames.double()
    with torch.inference_mode():
        basis = torch.cat([torch.zeros(1, d, dtype=frames.dtype), torch.eye(d, dtype=frames.dtype)])
        out = torch.cat([features(b) for b in basis.split(4096)])
        offset, weights = out[0], out[1:] - out[0]
        y = torch.cat([features(b) for b in frames.split(4096)])
    err = (offset + frames @ weights - y).abs().max() / y.std(0).max()
    if err > AFFINE_TOLERANCE:
        raise SystemExit(
            f"results_ale_weights: the features are not affine in the pixels (largest error "
            f"{float(err):.3g} of their spread, tolerance {AFFINE_TOLERANCE}); this script "
            "reads linear features only (features=sfa_linear, pca)"
        )
    return weights, offset


def quantile_bins(v: Tensor, bins: int) -> Tensor:
    """The index (0 .. bins-1) of each value of ``v`` among ``bins`` quantile bins."""
    edges = torch.quantile(v, torch.linspace(0, 1, bins + 1, dtype=v.dtype)[1:-1])
    return torch.bucketize(v.contiguous(), edges)


def read(value: Tensor, force: Tensor, bins: int) -> Reading:
    """The additive fit of ``value`` (N,) on the objects' binned RAM positions ``force``
    (N, len(DRIVING_FORCE_NAMES)); see the module docstring."""
    col = {name: force[:, i] for name, i in COLUMNS.items()}
    play = col["ball_in_play"] > 0
    ball = torch.full_like(value, bins * bins, dtype=torch.long)  # out of play: its own bin
    bx, by = quantile_bins(col["ball_x"][play], bins), quantile_bins(col["ball_y"][play], bins)
    ball[play] = bx * bins + by
    groups = {
        "ball": ball,
        "paddle": quantile_bins(col["paddle_y"], bins),
        "opponent": quantile_bins(col["opponent_y"], bins),
    }
    onehots = [torch.nn.functional.one_hot(g).double() for g in groups.values()]
    x = torch.cat([torch.ones_like(value)[:, None], *onehots], 1)
    coef = torch.linalg.lstsq(x, value[:, None], driver="gelsd").solution[:, 0]
    fit = x @ coef
    total = value.var(correction=0)
    r2 = 1 - ((fit - value) ** 2).mean() / total
    terms, start = {}, 1
    for name, oh in zip(groups, onehots, strict=True):
        terms[name] = oh @ coef[start : start + oh.shape[1]]
        start += oh.shape[1]
    shares = tuple(float(terms[t].var(correction=0) / total) for t in TERMS)
    return Reading(
        r2=float(r2),
        shares=shares,  # type: ignore[arg-type]
        ball_slopes=tuple(  # type: ignore[arg-type]
            _slopes(terms["ball"][play], col["ball_x"][play], col["ball_y"][play])
        ),
        paddle_slope=_slopes(terms["paddle"], col["paddle_y"])[0],
        opponent_slope=_slopes(terms["opponent"], col["opponent_y"])[0],
    )


def _slopes(term: Tensor, *coords: Tensor) -> list[float]:
    """Least-squares slopes of ``term`` on ``coords`` (with an intercept)."""
    x = torch.stack([*coords, torch.ones_like(term)], 1)
    return [float(c) for c in torch.linalg.lstsq(x, term[:, None]).solution[:-1, 0]]


def colour(maps: Tensor, scale: int = 8, gap: int = 2) -> Image.Image:
    """Maps (R, H, W) side by side, each scaled to its largest |weight|: red up, blue down."""
    m = maps / maps.abs().amax((1, 2), keepdim=True).clamp_min(1e-30)
    pos, neg = m.clamp(min=0), (-m).clamp(min=0)
    rgb = torch.stack([1 - neg, 1 - pos - neg, 1 - pos], -1).clamp(0, 1)  # white at zero
    rgb = rgb.repeat_interleave(scale, 1).repeat_interleave(scale, 2)
    pad = torch.zeros(rgb.shape[0], rgb.shape[1], gap, 3)
    tiles = [t for r in range(rgb.shape[0]) for t in (rgb[r], pad[r])][:-1]
    return Image.fromarray((torch.cat(tiles, 1) * 255).round().byte().numpy())


def run_maps(exp: Any, ckpt: dict, bins: int) -> tuple[Tensor, list[Reading]]:
    """The pixel maps (R, H, W) of a run's final policies and a `Reading` of each."""
    features, center = final_policies(exp, ckpt)
    data = experiment_walk_data(exp, "analysis")
    frames = data.inputs.reshape(-1, data.inputs.shape[-1])
    force = data.driving_force.reshape(-1, data.driving_force.shape[-1]).double()
    weights, offset = affine_map(features, frames)
    k = weights.shape[1]
    w = center[:, :k].double()  # LinearPolicy's [w, b]; b only with rl.bias
    b = center[:, k].double() if center.shape[1] > k else torch.zeros(center.shape[0])
    pixel = weights @ w.T  # (D, R)
    value = frames.double() @ pixel + (offset @ w.T + b)  # (N, R): each policy's value
    readings = [read(value[:, r], force, bins) for r in range(w.shape[0])]
    return pixel.T.reshape(w.shape[0], *exp.task.frame_shape).float(), readings


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="train.py run directories (task=ale_pong)")
    ap.add_argument("--bins", type=int, default=8, help="quantile bins per RAM coordinate")
    ap.add_argument("--png", type=Path, help="write the maps here")
    args = ap.parse_args(argv)
    if args.bins < 2:
        sys.exit(f"results_ale_weights: --bins must be >= 2, got {args.bins}")
    # all checked before the work
    loaded = [(job, *checked_run(job, "results_ale_weights", frames=True)) for job in args.runs]
    torch.set_num_threads(1)
    print(
        "| run | policy | R^2 additive | share ball / paddle / opponent | ball on x, y | "
        "paddle on y | opponent on y |"
    )
    print("|---|---|---|---|---|---|---|")
    maps = []
    for job, exp, ckpt in loaded:
        m, readings = run_maps(exp, ckpt, args.bins)
        maps.append(m)
        for r, p in enumerate(readings):
            shares = " / ".join(f"{s:.2f}" for s in p.shares)
            print(
                f"| {job.name} | {r} | {p.r2:.3f} | {shares} | {p.ball_slopes[0]:+.4f}, "
                f"{p.ball_slopes[1]:+.4f} | {p.paddle_slope:+.4f} | {p.opponent_slope:+.4f} |"
            )
    if args.png:
        colour(torch.cat(maps)).save(args.png)
        print(f"maps: {args.png}")


if __name__ == "__main__":
    main()

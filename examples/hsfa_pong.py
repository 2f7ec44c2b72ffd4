"""Hierarchical SFA on frames too large for flat SFA's pixel covariance.

`hsfa_stack(image_shape)` cuts the frame into overlapping receptive fields, fits one SFA
block shared by all fields, joins the fields' outputs into a smaller grid, repeats, and
ends with a flat top. Input and output are the same as a flat stack's: (..., T, H*W) frames
in, (..., T, 32) slow features out.

    python examples/hsfa_pong.py          # writes docs/figures/hsfa_pong.png
"""

from __future__ import annotations

import argparse

import torch

import torch_sfa
from _common import FIGURES, pyplot
from torch_sfa.envs import Pong, collect


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=60, help="frame side in pixels")
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--figure", default=str(FIGURES / "hsfa_pong.png"), help="'' for none")
    args = parser.parse_args(argv)

    # --8<-- [start:core]
    train = collect(Pong(args.envs, image_size=args.size), args.steps, seed=0)
    test = collect(Pong(args.envs, image_size=args.size), args.steps, seed=1)
    hsfa = torch_sfa.hsfa_stack((args.size, args.size), seed=0)
    print(hsfa.__class__.__name__, "with", len(hsfa), "layers; levels:")
    for level in torch_sfa.hsfa.hsfa_plan((args.size, args.size)):
        print("  ", level)
    torch_sfa.fit(hsfa, train.frames, episode_starts=train.episode_starts)
    with torch.inference_mode():
        slow = hsfa(test.frames)  # (B, T, 32)
    names = Pong(1, image_size=args.size).driving_force_names
    idx, corr = torch_sfa.best_correlations(slow, test.driving_force)
    for name, i, r in zip(names, idx.tolist(), corr.tolist(), strict=True):
        print(f"  {name:9s} best feature {i:2d}  corr {r:+.3f} (held-out)")
    # --8<-- [end:core]

    plt = pyplot() if args.figure else None
    if plt is not None:
        fig, axes = plt.subplots(1, 3, figsize=(10, 2.6))
        axes[0].imshow(test.frames[0, 10].reshape(args.size, args.size).numpy(), cmap="gray")
        axes[0].set_title(f"a {args.size}x{args.size} frame")
        axes[0].set_xticks([])
        axes[0].set_yticks([])
        df = test.driving_force[0, :200]
        for ax, j in zip(axes[1:], (names.index("paddle_y"), names.index("ball_y")), strict=True):
            y = slow[0, :200, idx[j]]
            ax.plot(
                ((df[:, j] - df[:, j].mean()) / df[:, j].std()).numpy(), "k", lw=1, label=names[j]
            )
            ax.plot((y * torch.sign(corr[j])).numpy(), lw=1, label=f"feature {int(idx[j])}")
            ax.set_xlabel("time step")
            ax.legend(fontsize=7, loc="upper right")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=90)
        plt.close(fig)
        print(f"wrote {args.figure}")
    return {f"corr_{n}": abs(r) for n, r in zip(names, corr.tolist(), strict=True)} | {
        "out_shape": tuple(slow.shape)
    }


if __name__ == "__main__":
    main()

"""Slow features that keep learning: an online stack recovers after the camera moves.

A stack of `OnlineSFA` layers is fitted like any stack, then `torch_sfa.online.update`
feeds it the stream. Here the camera moves one pixel to the right: the fitted features
lose the ball, the frozen stack stays broken, the online one (layers taking turns,
each refitted on the last block of frames) finds it again.

    python examples/online_drift.py          # writes docs/figures/online_drift.png
"""

from __future__ import annotations

import argparse

import torch

import torch_sfa
from _common import FIGURES, pyplot
from torch_sfa.envs import Pong, collect
from torch_sfa.online import online_sfa_stack, update


def ball_y_corr(stack: torch.nn.Module, data) -> float:
    """The best |r| of any output with the ball's height (driving force column 1)."""
    with torch.inference_mode():
        y = stack(data.frames)
    return float(torch_sfa.correlation(y, data.driving_force)[1].abs().max())


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=32)
    parser.add_argument("--steps", type=int, default=750, help="walk steps per block")
    parser.add_argument("--blocks", type=int, default=8, help="blocks after the drift")
    parser.add_argument("--figure", default=str(FIGURES / "online_drift.png"), help="'' for none")
    args = parser.parse_args(argv)
    block = args.envs * args.steps  # frames per refit

    # --8<-- [start:core]
    def walk(seed: int, steps: int, **drift):
        return collect(Pong(args.envs, image_size=10, seed=seed, **drift), steps, seed=seed)

    stack = online_sfa_stack(layers=2, out_features=16, window=block, solve_every=block, seed=0)
    train = walk(0, args.steps)
    torch_sfa.fit(stack, train.frames, episode_starts=train.episode_starts)
    frozen = online_sfa_stack(layers=2, out_features=16, seed=0)
    torch_sfa.fit(frozen, train.frames, episode_starts=train.episode_starts)

    test, moved = walk(1, 500), walk(1, 500, camera_x=1)
    print(f"ball y corr before the drift {ball_y_corr(stack, test):.3f}")
    stream = walk(2, args.blocks * args.steps, camera_x=1)  # the world after the drift
    curve = []
    for a in range(0, stream.frames.shape[1], 50):  # chunks of 50 steps, in time order
        update(stack, stream.frames[:, a : a + 50], stream.episode_starts[:, a : a + 50],
               schedule="sweep")  # fmt: skip
        if (a + 50) % args.steps == 0:  # a block is done: one layer was refitted
            curve.append(ball_y_corr(stack, moved))
            print(f"after {(a + 50) * args.envs:6d} frames: online {curve[-1]:.3f}, "
                  f"frozen {ball_y_corr(frozen, moved):.3f}")  # fmt: skip
    # --8<-- [end:core]

    plt = pyplot() if args.figure else None
    if plt is not None:
        fig, ax = plt.subplots(figsize=(5, 2.6))
        frames = [block * (i + 1) for i in range(len(curve))]
        ax.plot([0, *frames], [ball_y_corr(stack, test), *curve], "o-", label="online (sweep)")
        ax.axhline(ball_y_corr(frozen, moved), color="k", ls="--", label="frozen")
        ax.set_xlabel("frames after the camera moved")
        ax.set_ylabel("ball y |corr|")
        ax.set_ylim(0, 1)
        ax.legend(fontsize=8, loc="lower right")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=90)
        plt.close(fig)
        print(f"wrote {args.figure}")
    return {"before": ball_y_corr(frozen, test), "frozen": ball_y_corr(frozen, moved),
            "online": curve[-1]}  # fmt: skip


if __name__ == "__main__":
    main()

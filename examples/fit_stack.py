"""Fit one stack three ways (a tensor, a list of chunks, a stream) and look at what it found.

The data are random-walk videos of Pong, as the learning system records them. A stream is a
function that returns a fresh iterable of chunks: `fit` calls it once per fittable layer, so
memory holds one chunk plus the layers' statistics, never the whole video. Chunks split
along the sequences give the same statistics as the whole tensor (a time difference never
crosses a sequence), so all three fits agree up to float rounding.

    python examples/fit_stack.py          # writes docs/figures/fit_stack_eta.png
"""

from __future__ import annotations

import argparse

import torch
from torch import nn

import torch_sfa
from _common import FIGURES, pyplot
from torch_sfa.envs import AimedWalk, Pong, RandomWalk, collect


def make_stack() -> nn.Sequential:
    """Linear SFA to 16 features, then one quadratic SFA layer down to 8 (no noise, so the
    three fits can be compared exactly; `torch_sfa.stacks.sfa_stack` adds it)."""
    return nn.Sequential(
        torch_sfa.SFA(16), torch_sfa.QuadraticExpansion(), torch_sfa.SFA(8, clip=True)
    )


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=2000, help="frames per environment")
    parser.add_argument("--image-size", type=int, default=10)
    parser.add_argument("--figure", default=str(FIGURES / "fit_stack_eta.png"), help="'' for none")
    args = parser.parse_args(argv)

    # --8<-- [start:core]
    # the SFA phase's walk: a persistent random action that returns 20% of the balls
    walk = AimedWalk(RandomWalk(seed=1), aim_prob=0.2, seed=2)
    data = collect(Pong(args.envs, image_size=args.image_size), args.steps, walk, seed=0)
    frames, starts = data.frames, data.episode_starts  # (B, T, D) and (B, T) bool
    print(f"frames {tuple(frames.shape)}, {int(starts.sum())} episode starts")

    # 1. the whole tensor; episode starts drop the differences across a reset
    whole = torch_sfa.fit(make_stack(), frames, episode_starts=starts)

    # 2. a list of (chunk, starts) pairs: four groups of environments
    groups = [(f, s) for f, s in zip(frames.chunk(4), starts.chunk(4), strict=True)]
    chunked = torch_sfa.fit(make_stack(), groups)

    # 3. a stream: a function returning a fresh iterable (here a generator over the groups;
    # in real use it would render or read each chunk when asked)
    def stream():
        for f, s in zip(frames.chunk(4), starts.chunk(4), strict=True):
            yield f.clone(), s  # e.g. rendered or read from disk here

    streamed = torch_sfa.fit(make_stack(), stream)
    # --8<-- [end:core]

    with torch.no_grad():
        y = {
            name: m(frames)
            for name, m in [("whole", whole), ("chunks", chunked), ("stream", streamed)]
        }
    gap = max(float((y[k] - y["whole"]).abs().max()) for k in ("chunks", "stream"))
    print(f"largest difference between the three fits' outputs: {gap:.2e}")

    # --8<-- [start:analysis]
    _, eta = torch_sfa.slowness(y["whole"], starts)
    _, eta_pixels = torch_sfa.slowness(frames, starts)
    idx, corr = torch_sfa.best_correlations(y["whole"], data.driving_force)
    names = Pong(1, image_size=args.image_size).driving_force_names
    print("eta of the 8 features:", [round(v, 1) for v in eta.tolist()])
    print(f"slowest pixel: eta {float(eta_pixels.nan_to_num(float('inf')).min()):.1f}")
    for name, i, r in zip(names, idx.tolist(), corr.tolist(), strict=True):
        print(f"  {name:9s} best feature {i}  corr {r:+.3f}")
    # --8<-- [end:analysis]

    plt = pyplot() if args.figure else None
    if plt is not None:
        fig, ax = plt.subplots(figsize=(5, 3))
        ax.plot(range(1, 9), eta.numpy(), "o-", label="slow features")
        ax.axhline(
            float(eta_pixels.nan_to_num(float("inf")).min()),
            color="gray",
            ls="--",
            label="slowest pixel",
        )
        ax.set_xlabel("feature")
        ax.set_ylabel("eta (oscillations per episode)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.figure, dpi=90)
        plt.close(fig)
        print(f"wrote {args.figure}")
    return {
        "gap": gap,
        "eta_min": float(eta.min()),
        "eta_pixels_min": float(eta_pixels.nan_to_num(float("inf")).min()),
        **{f"corr_{n}": abs(r) for n, r in zip(names, corr.tolist(), strict=True)},
    }


if __name__ == "__main__":
    main()

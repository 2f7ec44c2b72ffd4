"""The toy problem of Wiskott & Sejnowski (2002): SFA finds the slow source sin(t).

Neither input varies slowly: x1 = sin(t) + cos(11 t)^2 and x2 = cos(11 t) both oscillate
eleven times faster than sin(t). No linear combination of them is slow, but a quadratic one
is: x1 - x2^2 = sin(t). A quadratic expansion followed by linear SFA finds it.

    python examples/toy_sfa.py            # writes docs/figures/toy_sfa.png
"""

from __future__ import annotations

import argparse
import math

import torch
from torch import nn

import torch_sfa
from _common import FIGURES, pyplot


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="time steps in [0, 2 pi]")
    parser.add_argument("--figure", default=str(FIGURES / "toy_sfa.png"), help="'' for none")
    args = parser.parse_args(argv)

    # --8<-- [start:core]
    t = torch.linspace(0, 2 * math.pi, args.steps, dtype=torch.float64)
    x = torch.stack([torch.sin(t) + torch.cos(11 * t) ** 2, torch.cos(11 * t)], dim=-1)  # (T, 2)

    flow = nn.Sequential(torch_sfa.QuadraticExpansion(), torch_sfa.SFA(out_features=1))
    torch_sfa.fit(flow, x)  # closed form: no epochs, no learning rate
    y = flow(x)[:, 0]  # (T,): zero mean, unit variance, the slowest feature

    corr = float(torch.corrcoef(torch.stack([y, torch.sin(t)]))[0, 1])
    _, eta_in = torch_sfa.slowness(x)
    _, eta_out = torch_sfa.slowness(y[:, None])
    print(f"eta of the inputs: {eta_in.tolist()}  (oscillations per sequence)")
    print(f"eta of the slowest feature: {float(eta_out[0]):.3f}, corr with sin(t): {corr:+.6f}")
    # --8<-- [end:core]

    plt = pyplot() if args.figure else None
    if plt is not None:
        fig, axes = plt.subplots(1, 3, figsize=(11, 2.8), sharex=True)
        for ax, v, title in [(axes[0], x[:, 0], "input x1"), (axes[1], x[:, 1], "input x2")]:
            ax.plot(t.numpy(), v.numpy(), lw=0.8)
            ax.set_title(title)
        axes[2].plot(t.numpy(), y.detach().numpy(), lw=2, label="SFA output y")
        axes[2].plot(
            t.numpy(),
            (torch.sin(t) / torch.sin(t).std(correction=0)).numpy(),
            "k--",
            lw=1,
            label="sin(t)",
        )
        axes[2].set_title(f"slowest feature (corr {corr:+.4f})")
        axes[2].legend(loc="lower left", fontsize=8)
        for ax in axes:
            ax.set_xlabel("t")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=90)
        plt.close(fig)
        print(f"wrote {args.figure}")
    return {"corr": corr, "eta_out": float(eta_out[0]), "eta_in_min": float(eta_in.min())}


if __name__ == "__main__":
    main()

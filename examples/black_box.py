"""FEM and the hill climber as black-box optimizers of any function (higher is better).

Both take a batch of R independent searches as one (R, d) center and work by ask / tell:
``ask(popsize)`` gives (R, P, d) candidates, you evaluate them however you like (here an
ellipsoid, in the learning system a batch of Pong games), and ``tell`` gets
their fitness (R, P). Nothing needs gradients.

    python examples/black_box.py          # writes docs/figures/black_box.png
"""

from __future__ import annotations

import argparse

import torch

from _common import FIGURES, pyplot
from torch_sfa.optim import FEM, HillClimber


# --8<-- [start:core]
def fitness(x: torch.Tensor) -> torch.Tensor:
    """Minus an ellipsoid of condition 100 around (3, ..., 3), for (..., d) points: maximum 0."""
    weights = torch.logspace(0, 2, x.shape[-1], dtype=x.dtype)
    return -(weights * (x - 3) ** 2).sum(-1)


def search(opt, generations: int, popsize: int) -> list[float]:
    """Run the ask/tell loop; return the median fitness of the R centers per generation."""
    curve = []
    for _ in range(generations):
        samples = opt.ask(popsize)  # (R, P, d)
        opt.tell(samples, fitness(samples))  # (R, P)
        curve.append(float(fitness(opt.center).median()))
    return curve


# --8<-- [end:core]


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20, help="independent searches R")
    parser.add_argument("--dim", type=int, default=5)
    parser.add_argument("--generations", type=int, default=1500)
    parser.add_argument("--figure", default=str(FIGURES / "black_box.png"), help="'' for none")
    args = parser.parse_args(argv)

    # --8<-- [start:run]
    start = torch.zeros(args.runs, args.dim, dtype=torch.float64)  # R searches from 0
    curves = {
        "FEM": search(FEM(start, std=0.5, seed=0), args.generations, popsize=1),
        "hill climber": search(HillClimber(start, std=0.05, seed=0), args.generations, 1),
    }
    # --8<-- [end:run]
    for name, curve in curves.items():
        print(f"{name:13s} median f after {args.generations} generations: {curve[-1]:.2e}")

    plt = pyplot() if args.figure else None
    if plt is not None:
        fig, ax = plt.subplots(figsize=(5, 3))
        for name, curve in curves.items():
            ax.semilogy([-f for f in curve], label=name)
        ax.set_xlabel("generation (1 evaluation per search)")
        ax.set_ylabel(f"-fitness, {args.dim}-D (median of {args.runs})")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.figure, dpi=90)
        plt.close(fig)
        print(f"wrote {args.figure}")
    return {name: curve[-1] for name, curve in curves.items()}


if __name__ == "__main__":
    main()

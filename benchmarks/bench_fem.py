"""FEM benchmark: evaluations to 1e-6 on the 10-D sphere, ask/tell overhead, rollout speed.

Run: ``python benchmarks/bench_fem.py``. Every figure is measured in this one run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from torch_sfa.optim import DEFAULTS, PYBRAIN, fem_ask, fem_init, fem_tell
from torch_sfa.rl import rollout


def evals_to_target(settings: dict, seeds: int = 5, budget: int = 10000, d: int = 10) -> list:
    """Evaluations until the center has f < 1e-6 (None: not reached), seeds batched."""
    g = torch.Generator().manual_seed(0)
    c = torch.rand(seeds, d, generator=g, dtype=torch.float64) * 10 - 5
    state = fem_init(c, std=2.0, **settings)
    hit = [None] * seeds
    for ev in range(1, budget + 1):
        x = fem_ask(state, 1, g)
        state = fem_tell(state, x, -(x**2).sum(-1))
        for i, f in enumerate((state.center**2).sum(-1).tolist()):
            if hit[i] is None and f < 1e-6:
                hit[i] = ev
        if all(h is not None for h in hit):
            break
    return hit


def overhead_us(r: int = 100, d: int = 9, popsize: int = 1, reps: int = 300) -> float:
    g = torch.Generator().manual_seed(0)
    state = fem_init(torch.zeros(r, d, dtype=torch.float64), std=1.0)
    fit = torch.zeros(r, popsize, dtype=torch.float64)
    for _ in range(20):
        state = fem_tell(state, fem_ask(state, popsize, g), fit)
    t = time.perf_counter()
    for _ in range(reps):
        x = fem_ask(state, popsize, g)
        state = fem_tell(state, x, -(x**2).sum(-1))
    return (time.perf_counter() - t) / reps * 1e6


def rollout_throughput(episodes: int = 4096, max_steps: int = 100) -> str:
    try:
        from torch_sfa.envs import Pong, collect
        from torch_sfa.fitting import fit
        from torch_sfa.stacks import sfa_stack
    except ImportError as err:
        return f"skipped (import failed: {err})"
    data = collect(Pong(64, image_size=10, seed=0), 500, seed=0)
    stack = fit(sfa_stack(5, 32, seed=0), data.frames, episode_starts=data.episode_starts)
    env = Pong(episodes, image_size=10, max_steps=max_steps, seed=1)
    params = 0.1 * torch.randn(64, episodes // 64, 33, generator=torch.Generator().manual_seed(0))
    rollout(env, stack, params, 5, seed=1)  # warm-up
    t = time.perf_counter()
    res = rollout(env, stack, params, max_steps, seed=2)
    dt = time.perf_counter() - t
    active = int(res.lengths.sum())
    batched = episodes * res.steps
    return (
        f"{active / dt:,.0f} active env steps/s, {batched / dt:,.0f} batched env steps/s "
        f"({episodes} episodes x {res.steps} steps, {active} active, {dt:.2f} s; "
        f"5-layer SFA stack, 32 features)"
    )


def _fmt(hits: list, budget: int) -> str:
    done = [h for h in hits if h is not None]
    if len(done) * 2 <= len(hits):  # median not reached
        return f"not reached in {budget} (per seed: {hits})"
    med = statistics.median(h if h is not None else float("inf") for h in hits)
    return f"median {med:.0f} (per seed: {hits})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--budget", type=int, default=10000)
    args = ap.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    print("10-D sphere, center ~ U[-5,5]^10, cov 4I, popsize 1, center f < 1e-6:")
    print(
        f"  ours    {DEFAULTS}: {_fmt(evals_to_target(DEFAULTS, budget=args.budget), args.budget)}"
    )
    print(f"  PyBrain {PYBRAIN}: {_fmt(evals_to_target(PYBRAIN, budget=args.budget), args.budget)}")
    print("  (reference: CMA-ES, the `cma` package, about 1200 evaluations)")
    for threads in sorted({torch.get_num_threads(), 1}, reverse=True):
        torch.set_num_threads(threads)
        one = overhead_us(popsize=1)
        fifty = overhead_us(popsize=50, reps=20)
        print(
            f"FEM overhead, R=100 searches, d=9, {threads} thread(s): ask/tell popsize 1 "
            f"{one:.0f} us; popsize 50 {fifty:.0f} us ({fifty / 50:.0f} us per sample)"
        )
        print(f"Pong 10x10 rollout, R x P = 4096, {threads} thread(s): {rollout_throughput()}")


if __name__ == "__main__":
    main()

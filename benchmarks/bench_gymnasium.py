"""GymnasiumEnv's overhead: env steps/s of the adapter against a plain loop over the same
Gymnasium vector env, measured in one run, and the end-to-end steps/s of a rollout with a
fitted feature stack in the loop (ALE Pong).

    python benchmarks/bench_gymnasium.py [--envs 8 32] [--sizes 160 40] [--steps 200]

The plain loop is ``env.envs.step(actions)`` on the adapter's own ``SyncVectorEnv`` (the
same wrapped ALE envs: frame skip 4 with max-pooling, sticky actions, the RAM driving force
in ``info``) with random numpy actions: what a user writes without the adapter. The adapter
adds the action mapping, the frames in torch (crop, scale, resize) and the tensors. The two
alternate in blocks of ``--steps`` steps; medians of ``--repeats`` blocks. Torch runs on one
thread, as train.py steps envs (``step_threads``). The rollout row: ``rollout`` of a linear
policy on the 8 slowest features of an ``sfa_stack`` fitted on ``--fit-frames`` walk frames
of 40x40 ALE Pong (env steps/s, counting every env's steps).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import numpy as np  # noqa: E402
import torch  # noqa: E402

import torch_sfa as ts  # noqa: E402
from torch_sfa.envs import RandomWalk, collect, make_env  # noqa: E402
from torch_sfa.rl import rollout  # noqa: E402


def block_seconds(f, steps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(steps):
        f()
    return time.perf_counter() - t0


def overhead_row(n: int, size: int, steps: int, repeats: int) -> list[str]:
    env = make_env("ale_pong", n, seed=0, image_size=size, reuse_buffers=True)
    env.reset()
    rng = np.random.default_rng(0)
    actions = env.actions.actions

    def plain() -> None:
        env.envs.step(rng.choice(actions, n))

    def adapter() -> None:
        env.step(torch.rand(n) * 2 - 1)

    plain_t, adapter_t = [], []
    block_seconds(plain, 20), block_seconds(adapter, 20)  # warm up
    for _ in range(repeats):
        plain_t.append(block_seconds(plain, steps))
        adapter_t.append(block_seconds(adapter, steps))
    env.close()
    p, a = statistics.median(plain_t), statistics.median(adapter_t)
    return [
        f"{n}",
        f"{size}x{size}",
        f"{n * steps / p:,.0f}",
        f"{n * steps / a:,.0f}",
        f"{a / p - 1:+.1%}",
    ]


def rollout_row(fit_frames: int, runs: int, pop: int, max_steps: int) -> list[str]:
    env = make_env("ale_pong", 32, seed=0, image_size=40, reuse_buffers=True, final_obs=False)
    walk = RandomWalk(rate=1.0, noise=0.0, retarget_prob=0.2, seed=1)
    data = collect(env, fit_frames // 32, walk)
    env.close()
    stack = ts.fit(ts.sfa_stack(seed=0), data.frames, episode_starts=data.episode_starts).eval()

    def features(x: torch.Tensor) -> torch.Tensor:
        return stack(x)[:, :8]

    env = make_env("ale_pong", runs * pop, seed=1, image_size=40, reuse_buffers=True)
    params = torch.randn(runs, pop, 9, generator=torch.Generator().manual_seed(0))
    t0 = time.perf_counter()
    result = rollout(env, features, params, max_steps)
    seconds = time.perf_counter() - t0
    env.close()
    steps = int(result.lengths.sum())
    return [f"{runs * pop}", "40x40", f"{steps:,}", f"{steps / seconds:,.0f}"]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, nargs="+", default=[8, 32])
    p.add_argument("--sizes", type=int, nargs="+", default=[160, 40])
    p.add_argument("--steps", type=int, default=200, help="steps per timed block")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--fit-frames", type=int, default=8000)
    p.add_argument("--rollout-steps", type=int, default=500)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    print("| envs | frames | plain loop steps/s | GymnasiumEnv steps/s | overhead |")
    print("|---|---|---|---|---|")
    for n in args.envs:
        for size in args.sizes:
            print("| " + " | ".join(overhead_row(n, size, args.steps, args.repeats)) + " |")
    print("\n| rollout envs | frames | env steps | steps/s (stack + policy + env) |")
    print("|---|---|---|---|")
    print("| " + " | ".join(rollout_row(args.fit_frames, 3, 10, args.rollout_steps)) + " |")


if __name__ == "__main__":
    main()

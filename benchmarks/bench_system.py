"""Env steps/s of the whole learning system (env + 5-layer SFA stack + linear policy),
batched, beside a per-step loop in the thesis' style, measured in the same run.

1. Fit the thesis stack (Noise -> SFA(32) -> [Noise -> PolynomialExpansion(2) -> SFA(32)] x 4)
   on random-walk frames of Pong (default 10x10).
2. Batched, full batch: ``N = R x P`` (default 4096) environments, each step renders N
   frames, runs the stack on the (N, D) batch and one LinearPolicy evaluation, for a fixed
   number of steps (no episode ends: the throughput of the parts).
3. Batched generation: ``torch_sfa.rl.rollout``, the RL phase's rollout (finished episodes
   drop out of the feature and policy computation, the env steps only the active ones);
   env steps = steps inside episodes.
4. Thesis style, one environment: per step one Pillow frame (drawn at 4x, box-downsampled,
   ``bench_envs.pillow_pong``), one stack forward on a (1, D) tensor, one policy evaluation
   and one physics step; with the time per part.

    python benchmarks/bench_system.py [--image-size 10] [--envs 4096] [--steps 50]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

# a sibling script: run as a script, this file's folder is on sys.path
from bench_envs import pillow_pong

from torch_sfa import fit, sfa_stack
from torch_sfa.envs import Pong, collect
from torch_sfa.rl import LinearPolicy, rollout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--image-size", type=int, default=10)
    ap.add_argument("--paddle-speed", type=float, default=15.0)
    ap.add_argument("--envs", type=int, default=4096, help="R x P")
    ap.add_argument("--popsize", type=int, default=64)
    ap.add_argument("--steps", type=int, default=50, help="steps of the full-batch timing")
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--k", type=int, default=8)
    ap.add_argument("--loop-steps", type=int, default=2000, help="steps of the per-step loop")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    n, N, k = args.image_size, args.envs, args.k
    print(
        f"Pong {n}x{n}, torch {torch.__version__}, threads {torch.get_num_threads()}, "
        f"N = R x P = {N}, k = {k}"
    )

    t0 = time.perf_counter()
    data = collect(
        Pong(10, n, args.paddle_speed, seed=args.seed), args.frames // 10, seed=args.seed
    )
    stack = fit(sfa_stack(seed=args.seed), data.frames, episode_starts=data.episode_starts)
    print(f"fit the 5-layer SFA stack on {args.frames} frames: {time.perf_counter() - t0:.1f}s")

    def features(x: torch.Tensor) -> torch.Tensor:
        return stack(x)[:, :k]

    policy = LinearPolicy(k)
    gen = torch.Generator().manual_seed(1)
    R, P = N // args.popsize, args.popsize
    params = 0.5 * torch.randn(R, P, k + 1, generator=gen)

    # 2. full batch, fixed steps (the parts' throughput)
    env = Pong(N, n, args.paddle_speed, seed=args.seed)
    obs, _ = env.reset(seed=1)
    times = {"env": 0.0, "stack": 0.0, "policy": 0.0}
    with torch.no_grad():
        for s in range(args.steps + 3):
            if s == 3:
                times = dict.fromkeys(times, 0.0)
            t = time.perf_counter()
            f = features(obs.reshape(N, -1))
            t1 = time.perf_counter()
            a = policy(params, f.reshape(R, P, k)).reshape(N)
            t2 = time.perf_counter()
            obs, *_ = env.step(a)
            t3 = time.perf_counter()
            times["stack"] += t1 - t
            times["policy"] += t2 - t1
            times["env"] += t3 - t2
    tot = sum(times.values())
    full = N * args.steps / tot
    parts = ", ".join(f"{key} {v / args.steps * 1e3:.2f} ms" for key, v in times.items())
    print(f"batched, full batch of {N}: {full:,.0f} env steps/s  (per step: {parts})")

    # 3. a generation with episode ends
    t = time.perf_counter()
    ref = rollout(env, features, params, 1000, policy=policy, seed=5)
    t_ref = time.perf_counter() - t
    steps_ref = int(ref.lengths.sum())
    print(
        f"batched generation, torch_sfa.rl.rollout: {steps_ref:,} env steps in "
        f"{t_ref:.2f}s = {steps_ref / t_ref:,.0f} env steps/s ({ref.steps} batch steps)"
    )

    # 4. thesis style: one env, one Pillow frame, one (1, D) stack pass, one policy per step
    one = Pong(1, n, args.paddle_speed, seed=args.seed)
    one.reset(seed=3)
    w = params[0, :1]  # (1, k + 1)
    lt = {"pillow": 0.0, "stack": 0.0, "policy": 0.0, "physics": 0.0}
    p = one.params
    state = one.state
    with torch.no_grad():
        for _ in range(args.loop_steps):
            t = time.perf_counter()
            df = one.dynamics.driving_force(state)[0].double().numpy()
            img = pillow_pong(df, one)
            t1 = time.perf_counter()
            y = stack(torch.from_numpy(img.reshape(1, -1)))[:, :k]
            t2 = time.perf_counter()
            a = policy(w, y)
            t3 = time.perf_counter()
            state, _, term, trunc = one.dynamics.step(state, a, p)
            if bool(term | trunc):
                state = one.dynamics.reset(p, 1, one.generator, one.device, one.dtype)
            t4 = time.perf_counter()
            lt["pillow"] += t1 - t
            lt["stack"] += t2 - t1
            lt["policy"] += t3 - t2
            lt["physics"] += t4 - t3
    ltot = sum(lt.values())
    loop = args.loop_steps / ltot
    parts = ", ".join(f"{key} {v / args.loop_steps * 1e6:.0f} us" for key, v in lt.items())
    print(f"thesis-style per-step loop: {loop:,.0f} env steps/s  (per step: {parts})")
    print(
        f"ratio batched/per-step: full batch {full / loop:,.0f}x, "
        f"generation {steps_ref / t_ref / loop:,.0f}x"
    )
    _ = np  # numpy is used through pillow_pong's arrays


if __name__ == "__main__":
    main()

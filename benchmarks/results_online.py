"""Online SFA (issue 16) on Pong: stationarity against batch SFA, recovery after a drift,
and the update throughput with the solve cost apart.

The data are the experiment's own random walks (``build`` of ``conf/``, the SFA-phase walk
and its seeds): the stack is fitted on ``collect.frames`` walk frames as in ``train.py``, the
correlations are table 4.1's (the best |r| of the 8 slowest outputs with each driving-force
component) on a fresh analysis walk of the world the features face.

1. Stationarity: the thesis stack fitted in batch, and the `online_sfa_stack` fitted the same
   way and then updated on ``--frames`` more walk frames of the same world.
2. Drift: the world changes (``--drift camera_x=1``, any PongParams fields); the frozen
   stack and the online one (updating on a walk of the new world) measured every
   ``--every`` frames; recovery = the first count of frames after which every component
   is back to >= 0.9 of its pre-drift correlation.
   ``--parts spread``: batch stacks fitted on five different walks of the same world, the
   sampling spread an online stack's fluctuations compare with.
3. Throughput: ``update`` frames/s on one thread without solves, per schedule, and the
   seconds of one solve per layer.
4. IncSFA (``--parts incsfa_stationary,incsfa_drift,incsfa_speed``): the same three
   measurements for ``online_sfa_stack(kind="incsfa")`` at each ``--whiten-dims`` value
   (half-life ``--inc-half-life``), its throughput as a ratio against the exact sweep
   measured in the same run; ``incsfa_layers``: the first two layers fitted alone (SFA
   and IncSFA), where the features are lost. ``--parts incsfa_wide``: one layer on a
   synthetic 1024-wide stream whose slow sources carry the most variance (IncSFA's
   assumption), against OnlineSFA's accumulation.
5. RL (``--parts rl``): ``train.py`` with the drift at ``--rl-drift-at`` and the online walk,
   once with the frozen thesis stack (``features=sfa``, only measured) and once with
   ``features=sfa_online`` (same seeds), into ``--rl-dir``/{frozen,online} (runs that have a
   metrics.json are read, not rerun); prints the reward and the correlations per block of
   episodes from their metrics.json.

    python benchmarks/results_online.py --image-size 10 --drift camera_x=1
    python benchmarks/results_online.py --parts rl --rl-dir outputs/runs/online_drift
    python benchmarks/results_online.py --parts incsfa_stationary,incsfa_drift,incsfa_speed
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

import torch_sfa as ts
from torch_sfa.experiment import build
from torch_sfa.experiment.sfa_phase import collect_walk_data
from torch_sfa.layers import PolynomialExpansion
from torch_sfa.online import online_layers, online_sfa_stack, update

ROOT = Path(__file__).resolve().parents[1]
COMPONENTS = ("ball_x", "ball_y", "paddle_y")  # table 4.1


def parse_drift(items: list[str]) -> dict[str, float | int]:
    out: dict[str, float | int] = {}
    for item in items:
        key, _, value = item.partition("=")
        out[key] = int(value) if value.lstrip("-").isdigit() else float(value)
    return out


def table_corr(stack: torch.nn.Module, data, names: tuple[str, ...], k: int = 8) -> list[float]:
    """Table 4.1: per component, the best |r| among the k slowest outputs."""
    with torch.no_grad():
        y = stack(data.inputs)
    _, eta = ts.slowness(y, data.starts)
    slow = eta.argsort()[:k]
    r = ts.correlation(y[..., slow], data.driving_force).abs().max(1).values
    return [float(r[names.index(c)]) for c in COMPONENTS]


def fmt(values: list[float]) -> str:
    return " / ".join(f"{v:.3f}" for v in values)


def print_recovery(curve: list[tuple[int, list[float]]], before: list[float], name: str) -> None:
    """The table of a stack's correlations after the drift, and the first measurement at
    >= 0.9 of the pre-drift correlations ``before`` in every column."""
    print(f"\n| frames after the drift | {name} | >= 0.9 of pre-drift |\n|---|---|---|")
    recovered = None
    for n, c in curve:
        ok = all(x >= 0.9 * y for x, y in zip(c, before, strict=True))
        recovered = n if ok and recovered is None else recovered
        print(f"| {n} | {fmt(c)} | {'yes' if ok else 'no'} |")
    print(f"recovered after: {recovered if recovered is not None else 'not within'} frames")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--image-size", type=int, default=10)
    ap.add_argument("--half-life", type=float, default=float("inf"), help="frames")
    ap.add_argument("--window", type=int, default=96000, help="frames (0: none)")
    ap.add_argument("--solve-every", type=int, default=16000, help="frames")
    ap.add_argument("--frames", type=int, default=192000, help="update frames per part")
    ap.add_argument("--every", type=int, default=32000, help="frames between measurements")
    ap.add_argument("--steps", type=int, default=50, help="time steps per update chunk")
    ap.add_argument("--drift", nargs="*", default=["camera_x=1"], help="PongParams fields")
    ap.add_argument("--schedule", default="sweep", choices=("sweep", "swap", "cascade"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (speed parts)")
    ap.add_argument(
        "--matmul-dtype", default=None, choices=("float32", "float64"), help="exact stacks"
    )
    ap.add_argument("--parts", default="stationary,drift,speed")
    ap.add_argument("--whiten-dims", default="32,64", help="IncSFA parts: whiten_dim values")
    ap.add_argument("--inc-half-life", type=float, default=96000, help="IncSFA parts: frames")
    ap.add_argument("--rl-dir", default="outputs/runs/online_drift")
    ap.add_argument("--rl-episodes", type=int, default=1000)
    ap.add_argument("--rl-drift-at", type=int, default=300)
    ap.add_argument("--rl-online-frames", type=int, default=48000)
    a = ap.parse_args()
    parts = set(a.parts.split(","))
    if parts == {"rl"}:
        rl_part(a)
        return
    torch.set_num_threads(a.threads)
    if parts == {"incsfa_wide"}:
        wide_part(a)
        return

    overrides = ["task=pong", f"task.image_size={a.image_size}", f"seed={a.seed}"]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[*overrides, "paths.output_dir=outputs/online"])
    exp = build(cfg)
    task, envs = exp.task, exp.collect.envs
    names = task.driving_force_names
    drifted = dataclasses.replace(
        task, params=dataclasses.replace(task.params, **parse_drift(a.drift))
    )

    def walk(t, frames: int, tag: str):
        return collect_walk_data(t, frames=frames, envs=envs, seed=a.seed, tag=tag)

    def online() -> torch.nn.Sequential:
        stack = online_sfa_stack(
            seed=a.seed,
            half_life=a.half_life,
            window=a.window or None,
            solve_every=a.solve_every,
            **({} if a.matmul_dtype is None else {"matmul_dtype": a.matmul_dtype}),
        )
        return ts.fit(stack, train.inputs, episode_starts=train.starts)

    def incsfa(whiten_dim: int) -> torch.nn.Sequential:
        stack = online_sfa_stack(
            seed=a.seed, kind="incsfa", whiten_dim=whiten_dim, half_life=a.inc_half_life
        )
        return ts.fit(stack, train.inputs, episode_starts=train.starts)

    def stream(stack, data, measure) -> list[tuple[int, list[float]]]:
        out, done = [], 0
        for t0 in range(0, data.inputs.shape[1], a.steps):
            x, s = data.inputs[:, t0 : t0 + a.steps], data.starts[:, t0 : t0 + a.steps]
            update(stack, x, s, schedule=a.schedule)
            done += x.shape[0] * x.shape[1]
            if done % a.every < envs * a.steps:
                out.append((done, measure(stack)))
        return out

    dims = [int(v) for v in a.whiten_dims.split(",")]

    def layer_corr(layer, inputs) -> list[float]:
        return table_corr(layer, dataclasses.replace(fresh, inputs=inputs), names)

    train = walk(task, exp.collect.frames, "collect")
    fresh = walk(task, exp.analysis.frames, "analysis")
    corr_names = " / ".join(COMPONENTS)
    forget = f"window {a.window}" if a.window else f"half_life {a.half_life:g}"
    size, every = f"{a.image_size}x{a.image_size}", a.solve_every
    print(f"Pong {size}, {forget}, {a.schedule}, solve_every {every}, "
          f"chunks of {envs} x {a.steps}; corr = {corr_names}")  # fmt: skip
    batch = ts.fit(ts.sfa_stack(seed=a.seed), train.inputs, episode_starts=train.starts)
    before = table_corr(batch, fresh, names)
    print(f"batch SFA: {fmt(before)}")

    if "spread" in parts:  # the sampling spread of a batch fit: other walks of one world
        print("\n| batch stack fitted on the walk | corr |\n|---|---|")
        for tag in ("collect", "online-b1", "online-b2", "online-b3", "online-b4"):
            data = walk(task, exp.collect.frames, tag)
            stack = ts.fit(ts.sfa_stack(seed=a.seed), data.inputs, episode_starts=data.starts)
            print(f"| {tag} | {fmt(table_corr(stack, fresh, names))} |")

    if "stationary" in parts:
        more = walk(task, a.frames, "online")
        stack = online()
        curve = stream(stack, more, lambda s: table_corr(s, fresh, names))
        print("\n| frames of updates | online | largest |diff| to batch |\n|---|---|---|")
        for n, c in curve:
            gap = max(abs(x - y) for x, y in zip(c, before, strict=True))
            print(f"| {n} | {fmt(c)} | {gap:.3f} |")

    if "drift" in parts:
        fresh_after = walk(drifted, exp.analysis.frames, "analysis-drift")
        frozen = table_corr(batch, fresh_after, names)
        print(f"\ndrift {' '.join(a.drift)}: frozen batch stack {fmt(frozen)}")
        stack = online()
        after = walk(drifted, a.frames, "online-drift")
        curve = stream(stack, after, lambda s: table_corr(s, fresh_after, names))
        print_recovery(curve, before, "online")

    speed_parts = {"speed", "incsfa_speed"} & parts
    if speed_parts:
        more = walk(task, envs * 500, "speed")
        steps = range(0, more.inputs.shape[1], a.steps)
        chunks = [(more.inputs[:, t : t + a.steps], more.starts[:, t : t + a.steps]) for t in steps]
        frames = envs * a.steps

        def median_time(stack, schedule: str) -> float:
            update(stack, *chunks[0], schedule=schedule)  # warm-up
            times = []
            for x, s in chunks[1:]:
                t0 = time.perf_counter()
                update(stack, x, s, schedule=schedule)
                times.append(time.perf_counter() - t0)
            return sorted(times)[len(times) // 2]

        stack = online()
        layers = online_layers(stack)
        for m in layers:
            m.solve_every = 10**12  # time the accumulation alone
        cascade = median_time(stack, "cascade")
        turns = []
        for k in range(len(layers)):  # layer k's turn: it has the fewest solves
            for i, m in enumerate(layers):
                m.solves = 1 if i == k else 2
            turns.append(median_time(stack, "sweep"))
        sweep = len(turns) / sum(1 / (frames / t) for t in turns)
        head = f"update frames/s ({a.threads} thread(s), median chunk)"
        print(f"\n| schedule | {head} |\n|---|---|")
        print(f"| cascade (every layer, every chunk) | {frames / cascade:,.0f} |")
        for k, t in enumerate(turns):
            print(f"| sweep, layer {k + 1}'s turn | {frames / t:,.0f} |")
        print(f"| sweep, over a whole sweep (equal frames per turn) | {sweep:,.0f} |")
        solves = []
        for m in online_layers(stack):
            t0 = time.perf_counter()
            m.solve()
            solves.append(time.perf_counter() - t0)
        print(f"\nsolve seconds per layer (bottom-up): {', '.join(f'{t:.3f}' for t in solves)}")
        if "incsfa_speed" in parts:
            print(f"\n| IncSFA, whiten_dim | {head} | ratio to the exact sweep |\n|---|---|---|")
            for p in dims:
                inc = frames / median_time(incsfa(p), "cascade")
                print(f"| {p} | {inc:,.0f} | {inc / sweep:.2f} |")

    if "incsfa_layers" in parts:  # where the features go: the first two layers alone
        with torch.no_grad():
            exact1 = ts.SFA(32).fit(train.inputs, train.starts)
            quad = torch.nn.Sequential(exact1, PolynomialExpansion(2))
            h, h_fresh = quad(train.inputs), quad(fresh.inputs)
            print("\n| layer (batch fits on the collect walk) | corr |\n|---|---|")
            print(f"| layer 1, SFA | {fmt(table_corr(exact1, fresh, names))} |")
            l2 = ts.SFA(32).fit(h, train.starts)
            print(f"| layer 2 on layer 1 (SFA), SFA | {fmt(layer_corr(l2, h_fresh))} |")
            for p in dims:
                l1 = ts.IncSFA(32, whiten_dim=min(p, 100)).fit(train.inputs, train.starts)
                print(f"| layer 1, IncSFA {min(p, 100)} | {fmt(table_corr(l1, fresh, names))} |")
                l2 = ts.IncSFA(32, whiten_dim=p).fit(h, train.starts)
                print(f"| layer 2 on layer 1 (SFA), IncSFA {p} | {fmt(layer_corr(l2, h_fresh))} |")

    if "incsfa_stationary" in parts:
        more = walk(task, a.frames, "online")
        for p in dims:
            stack = incsfa(p)
            fitted = table_corr(stack, fresh, names)
            curve = stream(stack, more, lambda s: table_corr(s, fresh, names))
            print(f"\nIncSFA whiten_dim {p}, half_life {a.inc_half_life:g}, fitted then updated")
            print("\n| frames of updates | IncSFA | largest |diff| to batch |\n|---|---|---|")
            gap = max(abs(x - y) for x, y in zip(fitted, before, strict=True))
            print(f"| 0 (the fit) | {fmt(fitted)} | {gap:.3f} |")
            for n, c in curve:
                gap = max(abs(x - y) for x, y in zip(c, before, strict=True))
                print(f"| {n} | {fmt(c)} | {gap:.3f} |")

    if "incsfa_drift" in parts:
        fresh_after = walk(drifted, exp.analysis.frames, "analysis-drift")
        print(f"\ndrift {' '.join(a.drift)}: frozen batch stack "
              f"{fmt(table_corr(batch, fresh_after, names))}")  # fmt: skip
        after = walk(drifted, a.frames, "online-drift")
        for p in dims:
            curve = stream(incsfa(p), after, lambda s: table_corr(s, fresh_after, names))
            print(f"\nIncSFA whiten_dim {p}, half_life {a.inc_half_life:g}")
            print_recovery(curve, before, "IncSFA")


def wide_part(a: argparse.Namespace, d: int = 1024, k: int = 4, n: int = 64) -> None:
    """A wide synthetic stream where IncSFA's assumption holds (the slow sources carry the
    most variance): k slow sinusoids and d - k white-noise sources of falling variance,
    rotated by a random orthogonal matrix. One layer, `OnlineSFA` (accumulation only) vs
    `IncSFA` at each ``--whiten-dims`` (align="match": one layer, its features themselves
    compared): update frames/s (1 thread, median chunk of n x ``--steps``) and each
    source's best |corr| with the outputs after ``--frames``."""
    g = torch.Generator().manual_seed(a.seed)
    mix = torch.linalg.qr(torch.randn(d, d, generator=g))[0]
    freqs = torch.linspace(0.01, 0.04, k)
    phase = torch.rand(n, 1, k, generator=g) * 6.283
    scale = torch.linspace(1.0, 0.1, d - k)

    def chunk(t0: int) -> tuple[torch.Tensor, torch.Tensor]:
        steps = torch.arange(t0, t0 + a.steps, dtype=torch.float32)[None, :, None]
        slow = torch.sin(steps * freqs + phase) * 3
        fast = torch.randn(n, a.steps, d - k, generator=g) * scale
        return torch.cat([slow, fast], -1) @ mix.T, slow

    def measure(layer, frames: int) -> tuple[float, list[float]]:
        times = []
        for t0 in range(0, frames // n, a.steps):
            x, slow = chunk(t0)
            start = time.perf_counter()
            layer.update(x)
            times.append(time.perf_counter() - start)
        fps = n * a.steps / sorted(times[1:])[len(times) // 2]
        if not layer.is_fitted:  # OnlineSFA timed without solves: one solve at the end
            layer.solve()
        x, slow = chunk(frames // n)
        y = layer(x).reshape(-1, k)
        r = ts.correlation(y[None], slow.reshape(1, -1, k)).abs().max(0).values
        return fps, [float(v) for v in r]

    exact = ts.OnlineSFA(k, solve_every=10**12)
    exact_fps, exact_r = measure(exact, a.frames)
    print(f"wide stream: D {d}, {k} slow sources, chunks of {n} x {a.steps}")
    print("\n| layer | update frames/s | ratio to OnlineSFA | |corr| with the sources |")
    print("|---|---|---|---|")
    print(f"| OnlineSFA (accumulation; one solve) | {exact_fps:,.0f} | 1.00 | {fmt(exact_r)} |")
    for p in [int(v) for v in a.whiten_dims.split(",")]:
        fps, r = measure(ts.IncSFA(k, whiten_dim=p, align="match"), a.frames)
        print(f"| IncSFA whiten_dim {p} | {fps:,.0f} | {fps / exact_fps:.1f} | {fmt(r)} |")


def rl_part(a: argparse.Namespace) -> None:
    """Frozen and online features through train.py, side by side (see the docstring)."""
    root = Path(a.rl_dir)
    common = [
        f"task.image_size={a.image_size}",
        f"seed={a.seed}",
        f"rl.episodes={a.rl_episodes}",
        f"online.frames={a.rl_online_frames}",
        f"task.drift.at_episode={a.rl_drift_at}",
        *(f"task.drift.{d}" for d in a.drift),
        "logging.progress=false",
    ]
    runs = {"frozen": "features=sfa", "online": "features=sfa_online"}
    metrics = {}
    for name, features in runs.items():
        out = root / name
        if not (out / "metrics.json").exists():
            cmd = [sys.executable, "train.py", "task=pong", features, *common]
            subprocess.run([*cmd, f"hydra.run.dir={out}"], cwd=ROOT, check=True)
        metrics[name] = json.loads((out / "metrics.json").read_text())
    per_gen = len(metrics["frozen"]["reward_curve"]) // len(
        metrics["frozen"]["online_corr"]["ball_y"]
    )
    block = max(per_gen, a.rl_episodes // 10)
    print(f"train.py {' '.join(common)}; drift at episode {a.rl_drift_at}")
    cols = ["reward", "ball y |r|", "paddle |r|"]
    head = " | ".join(f"{c} {n}" for c in cols for n in runs)
    print(f"\n| episodes | {head} |\n|---|" + "---|" * (2 * len(cols)))
    for start in range(0, a.rl_episodes, block):
        row = [f"{start + 1}-{start + block}"]
        for key in ("reward_curve",):
            for name in runs:
                curve = metrics[name][key][start : start + block]
                row.append(f"{sum(curve) / len(curve):.3f}")
        for comp in ("ball_y", "paddle_y"):
            for name in runs:
                corr = metrics[name]["online_corr"][comp][
                    start // per_gen : (start + block) // per_gen
                ]
                row.append(f"{sum(corr) / len(corr):.3f}")
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()

"""Hierarchical SFA on large Pong frames through ``train.py``: correlations, fit cost per
pixel, the SFA phase's time and the whole run's peak memory, per image size.

Each size is one ``train.py`` job (its own process, so its peak RSS is its own, read with
``os.wait4``); the numbers come from the job's ``metrics.json``::

    python benchmarks/results_hsfa.py --sizes 50 100 200 --out outputs/results_hsfa \\
        -- rl.runs=1 rl.episodes=10

Everything after ``--`` is passed to every job (here: a token RL phase, since the SFA phase
is what is measured; drop it for the full thesis budget). ``--features sfa`` runs the flat
thesis stack instead. Columns: ``fit s`` = metrics.json ``fit_seconds``; ``ns/frame/px`` =
fit seconds per training frame per pixel; ``x first`` = that against the first size;
``sfa s`` = the SFA phase (collect + fit + analysis: ``sfa_seconds``); ``peak GB`` = the
job's peak RSS; ``ball x`` / ``ball y`` / ``paddle`` = best |corr| of the policy's k
slowest features with each on held-out frames; ``last500`` = mean reward of the last 500
episodes (only meaningful with a full RL phase).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_job(overrides: list[str], run_dir: Path) -> tuple[dict, float, float]:
    """``train.py overrides`` into ``run_dir``: (metrics.json, wall seconds, peak RSS GB)."""
    cmd = [sys.executable, "train.py", *overrides, f"hydra.run.dir={run_dir}"]
    cmd += ["logging.progress=false", "logging.figures=false"]
    print("+ " + shlex.join(["python", *cmd[1:]]), flush=True)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"train.py failed with exit code {proc.returncode}")
    metrics = json.loads((run_dir / "metrics.json").read_text())
    return metrics, wall, usage.ru_maxrss / 2**20  # ru_maxrss is in KiB on Linux


def best_of(metrics: dict, name: str) -> float:
    return abs(float(metrics["correlation"][name]["corr"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 100, 200])
    parser.add_argument("--features", default="hsfa")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "results_hsfa")
    parser.add_argument("overrides", nargs="*", help="passed to every train.py job")
    args = parser.parse_args()
    rows = []
    for size in args.sizes:
        run_dir = (args.out / f"{args.features}_{size}x{size}_seed{args.seed}").resolve()
        overrides = [
            "task=pong",
            f"task.image_size={size}",
            f"features={args.features}",
            f"seed={args.seed}",
            f"paths.outputs={args.out.resolve()}",
            *args.overrides,
        ]
        metrics, wall, peak = run_job(overrides, run_dir)
        frames = int(metrics.get("frames_collected") or 96000)
        per_px = metrics["fit_seconds"] / frames / size**2 * 1e9
        rows.append((size, metrics, wall, peak, per_px))
    first = rows[0][4]
    print(f"\nfeatures={args.features}, seed={args.seed}, extra: {' '.join(args.overrides)}\n")
    print(
        "| size | fit s | ns/frame/px | x first | sfa s | job s | peak GB "
        "| ball x | ball y | paddle | last500 |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for size, m, wall, peak, per_px in rows:
        sfa = m.get("sfa_seconds")
        sfa_s = f"{sfa:.0f}" if isinstance(sfa, (int, float)) else "-"
        print(
            f"| {size}x{size} | {m['fit_seconds']:.1f} | {per_px:.2f} | {per_px / first:.2f} "
            f"| {sfa_s} | {wall:.0f} | {peak:.2f} | {best_of(m, 'ball_x'):.3f} "
            f"| {best_of(m, 'ball_y'):.3f} | {best_of(m, 'paddle_y'):.3f} "
            f"| {m['last500_reward']:.2f} |"
        )


if __name__ == "__main__":
    main()

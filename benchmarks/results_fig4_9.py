"""Figure 4.9 (and any other train.py sweep) from Hydra multirun directories.

Reads every job of one or more ``python train.py -m ...`` sweep directories (each job's
``metrics.json``, ``.hydra/overrides.yaml``, ``.hydra/config.yaml`` and ``train.log``),
prints a markdown table per sweep and writes the low-pass-filtered mean reward curves of all
jobs (the thesis' figure 4.9) as a PNG, one panel per task setting.

Read existing sweeps::

    python benchmarks/results_fig4_9.py outputs/multirun/fig4_9_easy_20x5000 \\
        outputs/multirun/fig4_9_hard_20x3000 --name fig4_9_pong_10_train

or launch the sweep first (train.py's own multirun, with ``hydra.sweep.dir`` set to the
directory given by ``--sweep-dir``), then read it::

    python benchmarks/results_fig4_9.py --sweep-dir outputs/multirun/fig4_9_easy \\
        --name fig4_9_easy --launch features=driving_force,pca,pca_ica,sfa task=pong \\
        task.image_size=10 task.paddle_speed=15 experiment=thesis

Columns: ``final`` = metrics.json ``final_reward`` (mean over runs of the last episode),
``last10%`` = ``last10_reward``, ``last500`` = mean over runs and the last 500 episodes,
``runs>=9.5`` = runs whose own last-500 mean is at least 9.5 (near-optimal Pong; only
where metrics.json has ``run_last500_reward``), ``rl s`` = RL phase seconds, ``job s`` =
job wall time (first line of the job's train.log to metrics.json), ``steps/s`` = RL env
steps per second of rollout.

The filter is ``torch_sfa.analysis.moving_average``, a trailing moving average over ``--filter``
episodes (default episodes/50; the thesis says only "low-pass filtered").
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import torch
import yaml

from torch_sfa.analysis import moving_average

ROOT = Path(__file__).resolve().parents[1]
ORDER = ["driving_force", "driving_force_noise", "sfa_driving_force", "pca", "pca_ica", "sfa"]


def launch(sweep_dir: Path, overrides: list[str]) -> float:
    """Run ``train.py -m overrides`` into ``sweep_dir``; return its wall time in seconds."""
    cmd = [sys.executable, "train.py", "-m", *overrides, f"hydra.sweep.dir={sweep_dir}"]
    cmd += ["logging.progress=false"]
    print("+ " + shlex.join(["python", *cmd[1:]]), flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True)
    wall = time.perf_counter() - t0
    print(f"sweep wall time {wall:.1f}s", flush=True)
    return wall


def _log_start(job: Path) -> float | None:
    """Timestamp of the first line of the job's log (Hydra's ``[YYYY-mm-dd HH:MM:SS,mmm]``)."""
    for log in sorted(job.glob("*.log")):
        with open(log) as f:
            line = f.readline()
        try:
            stamp = line[1 : line.index("]")]
            return datetime.strptime(stamp, "%Y-%m-%d %H:%M:%S,%f").timestamp()
        except ValueError:
            continue
    return None


def _method(features: dict, metrics: dict) -> str:
    """The features' name, with k where it is not the default 8 of the fitted stacks."""
    name = str(features.get("name", "?"))
    k = metrics.get("k")
    if features.get("stack") is not None and k is not None and k != 8:
        name += f" k={k}"
    return name


def read_job(job: Path) -> dict | None:
    metrics_path = job / "metrics.json"
    if not metrics_path.is_file():
        return None
    m = json.loads(metrics_path.read_text())
    hydra = job / ".hydra"
    overrides = yaml.safe_load((hydra / "overrides.yaml").read_text()) if hydra.is_dir() else []
    cfg = yaml.safe_load((hydra / "config.yaml").read_text()) if hydra.is_dir() else {}
    task = cfg.get("task", {})
    if task.get("name") == "pong":
        speed = float(task.get("paddle_speed") or 15)
        label = "easy" if speed >= 15 else "hard" if speed <= 5 else f"speed {speed:g}"
        task_str = f"pong {label} {task.get('image_size')}x{task.get('image_size')}"
    elif task.get("name") == "cartpole":
        task_str = f"cartpole {task.get('width')}x{task.get('height')}"
    else:
        task_str = str(task.get("name"))
    opt = cfg.get("optimizer", {})
    opt_str = str(opt.get("_target_", "?")).rsplit(".", 1)[-1]
    opt_str += "".join(
        f" {k} {opt[k]}" for k in ("std", "inflation", "min_std") if opt.get(k) is not None
    )
    if opt.get("restart_below") is not None:
        opt_str += f" restart below {opt['restart_below']} after {opt['restart_after']}"
    rl = cfg.get("rl", {})
    opt_str += f", pop {rl.get('popsize')}"
    if int(rl.get("episodes_per_sample") or 1) > 1:
        opt_str += f" x {rl['episodes_per_sample']} episodes"
    start = _log_start(job)
    wall = metrics_path.stat().st_mtime - start if start is not None else float("nan")
    runs = m.get("run_last500_reward")
    if "last500_reward" in m:
        last500 = m["last500_reward"]
    else:  # older metrics.json: from the curve (a mean over runs, so the same number)
        curve = m.get("reward_curve") or []
        tail = curve[-500:]
        last500 = sum(tail) / len(tail) if tail else float("nan")
    return {
        "job": job,
        "features": str(cfg.get("features", {}).get("name", "?")),
        "method": _method(cfg.get("features", {}), m),
        "task": task_str,
        "overrides": overrides,
        "optimizer": opt_str,
        "m": m,
        "last500": last500,
        # near-optimal play is a Pong notion (10 bounces); cart-pole returns are <= 0
        "near_optimal": None
        if runs is None or task.get("name") != "pong"
        else (sum(v >= 9.5 for v in runs), len(runs)),
        "wall": wall,
    }


def read_sweep(path: Path) -> list[dict]:
    jobs = [read_job(p) for p in sorted(path.iterdir()) if p.is_dir()] if path.is_dir() else []
    if (path / "metrics.json").is_file():  # a single run directory
        jobs.append(read_job(path))
    jobs = [j for j in jobs if j is not None]

    def key(j: dict) -> tuple:
        base = j["features"]
        method = ORDER.index(base) if base in ORDER else len(ORDER)
        return (j["task"], method, j["method"])

    return sorted(jobs, key=key)


def table(jobs: list[dict]) -> str:
    head = (
        "| method | task | optimizer | runs x episodes | final | last10% | last500 | runs>=9.5 "
        "| fit s | rl s | job s | env steps/s |"
    )
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    for j in jobs:
        m = j["m"]
        near = j["near_optimal"]
        near = "n/a" if near is None else f"{near[0]}/{near[1]}"
        rows.append(
            f"| {j['method']} | {j['task']} | {j['optimizer']} | {m['runs']} x {m['episodes']} "
            f"| {m['final_reward']:.3f} | {m['last10_reward']:.3f} | {j['last500']:.3f} | {near} "
            f"| {m['fit_seconds']:.1f} | {m['rl_seconds']:.1f} | {j['wall']:.0f} "
            f"| {m['env_steps_per_s']:,.0f} |"
        )
    return "\n".join(rows)


def run_spread(jobs: list[dict]) -> str:
    """Per job with per-run results: the spread of the runs' last-500 means and the restarts."""
    lines = []
    for j in jobs:
        runs = j["m"].get("run_last500_reward")
        if not runs:
            continue
        ordered = sorted(runs)
        line = (
            f"{j['method']}: per-run last500 min {ordered[0]:.3f}, median "
            f"{ordered[len(ordered) // 2]:.3f}, max {ordered[-1]:.3f}, "
            f"lowest five {', '.join(f'{v:.2f}' for v in ordered[:5])}"
        )
        restarts = j["m"].get("run_restarts")
        if restarts is not None:
            hit = [(r, v) for r, v in zip(restarts, runs, strict=True) if r > 0]
            line += f"; {len(hit)} runs restarted ({sum(restarts)} restarts)"
            if hit:
                line += ", their last500 " + ", ".join(f"{v:.2f}" for _, v in hit)
        lines.append(line)
    return "\n".join(lines)


def smooth(curve: list[float], window: int) -> list[float]:
    """``torch_sfa.analysis.moving_average`` of a metrics.json curve (trailing window)."""
    return moving_average(torch.tensor(curve, dtype=torch.float64), window).tolist()


def figure(jobs: list[dict], path: Path, window: int | None) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no figure", file=sys.stderr)
        return None
    jobs = [j for j in jobs if j["m"].get("reward_curve")]
    if not jobs:
        print("no job has a reward_curve in metrics.json: no figure", file=sys.stderr)
        return None
    tasks = list(dict.fromkeys(j["task"] for j in jobs))
    fig, axes = plt.subplots(1, len(tasks), figsize=(6.5 * len(tasks), 4.2), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        panel = [j for j in jobs if j["task"] == task]
        methods = [j["method"] for j in panel]
        for j in panel:
            curve = j["m"]["reward_curve"]
            w = window or max(1, len(curve) // 50)
            label = j["method"] + (f" ({j['optimizer']})" if methods.count(j["method"]) > 1 else "")
            base = j["features"]  # one colour per method in every panel
            color = f"C{ORDER.index(base)}" if base in ORDER and len(set(methods)) > 1 else None
            ax.plot(range(1, len(curve) + 1), smooth(curve, w), lw=1.6, label=label, color=color)
        runs = sorted({j["m"]["runs"] for j in panel})
        ax.set_title(f"{task}: mean of {'/'.join(map(str, runs))} runs, moving avg {w} episodes")
        ax.set_xlabel("episode")
        ax.set_ylabel("reward")
        if all(min(j["m"]["reward_curve"]) >= 0 for j in panel):
            ax.set_ylim(bottom=0)  # Pong; cart-pole returns are negative
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("dirs", nargs="*", type=Path, help="Hydra multirun (sweep) directories")
    ap.add_argument("--launch", nargs=argparse.REMAINDER, help="train.py -m overrides (last)")
    ap.add_argument("--sweep-dir", type=Path, help="hydra.sweep.dir for --launch")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    ap.add_argument("--name", default="fig4_9", help="file stem of the PNG")
    ap.add_argument("--filter", type=int, default=None, help="moving-average width (episodes)")
    args = ap.parse_args()
    dirs = list(args.dirs)
    if args.launch:
        if args.sweep_dir is None:
            ap.error("--launch needs --sweep-dir")
        launch(args.sweep_dir.absolute(), args.launch)
        dirs.append(args.sweep_dir)
    if not dirs:
        ap.error("give sweep directories or --launch")
    everything = []
    for d in dirs:
        jobs = read_sweep(d)
        if not jobs:
            print(f"{d}: no finished job (metrics.json)", file=sys.stderr)
            continue
        print(f"\n{d}  ({len(jobs)} jobs)\n")
        print(table(jobs))
        spread = run_spread(jobs)
        if spread:
            print("\n" + spread)
        everything += jobs
    if everything:
        path = figure(everything, args.out / f"{args.name}.png", args.filter)
        if path is not None:
            print(f"\nwrote {os.path.relpath(path, Path.cwd())}")


if __name__ == "__main__":
    main()

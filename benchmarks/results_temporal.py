"""Temporal features (issue 15): does a temporal layer put velocities into the slow features?

Runs ``train.py`` once per variant (the SFA phase at the configured collect budget, then a
token RL phase of one run x one generation) and prints, per driving-force component, the
largest |r| of any output feature with it (``metrics.json`` ``correlation``, measured on a
fresh walk), plus fit seconds. Example (docs/results.md, "Temporal features (issue 15)")::

    python benchmarks/results_temporal.py --task pong task.image_size=10
    python benchmarks/results_temporal.py --task cartpole --variants sfa,difference,echo_input

Extra arguments are train.py overrides added to every variant.

``--exact`` then measures each run's fitted stack again (from its checkpoint) on the same
fresh walk with the episode starts handed to the temporal layers
(`torch_sfa.layers.temporal.run_with_starts`: no difference across an episode start),
which ``train.py``'s analysis does not do, and adds ``lin``: the multiple correlation
sqrt(R^2) of a least-squares linear readout of all output features, i.e. what a linear
policy can read off them (best single features, as metrics.json, beside it).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: variant -> train.py overrides
VARIANTS: dict[str, list[str]] = {
    "sfa": ["features=sfa"],
    "time_frame": ["features=sfa", "task.time_frame=true"],
    "deltas": ["features=sfa", "features.deltas=true"],
    "velocities": ["features=sfa", "features.velocities=4"],
    "velocities8": ["features=sfa", "features.velocities=8"],
    "velocities_lags": [
        "features=sfa",
        "features.velocities=4",
        "features.velocity_lags=[5,10,20]",
    ],
    "difference": ["features=temporal_sfa", "features.stack.temporal=difference"],
    "delay3": ["features=temporal_sfa", "features.stack.temporal=delay", "features.stack.frames=3"],
    "echo_input": ["features=temporal_sfa", "features.stack.temporal=echo_state"],
    "echo_first_sfa": [
        "features=temporal_sfa",
        "features.stack.temporal=echo_state",
        "features.stack.at=first_sfa",
    ],
}


def run_variant(name: str, task: str, extra: list[str], out: Path, seed: int) -> dict:
    """One train.py job; returns its metrics.json with the wall seconds."""
    run_dir = out / f"{task}_{name}_seed{seed}"
    cmd = [sys.executable, "train.py", f"task={task}", *VARIANTS[name], *extra]
    cmd += [f"seed={seed}", "rl.runs=1", "rl.popsize=2", "rl.episodes=2", "rl.max_steps=10"]
    cmd += ["logging.progress=false", "logging.figures=false", f"hydra.run.dir={run_dir}"]
    print("+ " + shlex.join(["python", *cmd[1:]]), flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    metrics["wall_s"] = time.perf_counter() - t0
    return metrics


def exact(run_dir: Path) -> dict[str, tuple[float, float]]:
    """Per driving-force component: (best single |r|, linear-readout r) of the run's stack
    outputs on its fresh analysis walk, with the episode starts given to temporal layers."""
    import torch
    from results_ceiling import load_run

    from torch_sfa.analysis import best_correlations
    from torch_sfa.experiment.sfa_phase import experiment_walk_data, restore_features
    from torch_sfa.fitting import leaves
    from torch_sfa.layers.temporal import run_with_starts

    exp, ckpt = load_run(run_dir)
    features = restore_features(exp, ckpt["pipeline"])
    fresh = experiment_walk_data(exp, "analysis")
    with torch.no_grad():
        y = run_with_starts(leaves(features.stack), fresh.inputs, fresh.starts).double()
    df = fresh.driving_force.double()
    _, best = best_correlations(y, df)
    a = y.reshape(-1, y.shape[-1])
    a = torch.cat((a - a.mean(0), torch.ones_like(a[:, :1])), 1)
    out = {}
    for j, name in enumerate(exp.task.driving_force_names):
        target = df[..., j].reshape(-1)
        coef = torch.linalg.lstsq(a, target[:, None]).solution
        res = target - (a @ coef)[:, 0]
        r2 = 1 - float(res.square().mean() / target.var(correction=0).clamp_min(1e-300))
        out[name] = (abs(float(best[j])), max(r2, 0.0) ** 0.5)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="pong")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "temporal")
    parser.add_argument("--exact", action="store_true", help="re-measure with episode starts")
    parser.add_argument("--reuse", action="store_true", help="read runs already in --out")
    args, extra = parser.parse_known_args(argv)
    variants = args.variants.split(",")
    unknown = sorted(set(variants) - set(VARIANTS))
    if unknown:
        parser.error(f"unknown variants {unknown}; choose from {list(VARIANTS)}")
    rows = []
    for name in variants:
        run_dir = args.out / f"{args.task}_{name}_seed{args.seed}"
        if args.reuse and (run_dir / "metrics.json").exists():
            m = json.loads((run_dir / "metrics.json").read_text())
        else:
            m = run_variant(name, args.task, extra, args.out, args.seed)
        rows.append((name, m))
    names = list(rows[0][1]["correlation"])
    print("\n| variant | " + " | ".join(f"\\|r\\| {n}" for n in names) + " | outputs | fit s |")
    print("|---|" + "---|" * (len(names) + 2))
    for name, m in rows:
        corr = " | ".join(f"{abs(m['correlation'][n]['corr']):.3f}" for n in names)
        print(f"| {name} | {corr} | {m['num_features']} | {m['fit_seconds']:.0f} |")
    if not args.exact:
        return
    sys.path.insert(0, str(ROOT / "benchmarks"))
    print("\nWith episode starts, best single |r| / linear readout r:\n")
    print("| variant | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for name, _ in rows:
        e = exact(args.out / f"{args.task}_{name}_seed{args.seed}")
        cells = " | ".join(f"{e[n][0]:.2f} / {e[n][1]:.2f}" for n in names)
        print(f"| {name} | {cells} |", flush=True)


if __name__ == "__main__":
    main()

"""Thesis tables 4.1-4.4 and figures 4.1-4.8, 4.11-4.14: SFA on random-walk frames.

For each image size: collect random-walk frames (``--envs`` environments x
``--steps`` steps), fit the thesis stack (Noise -> SFA(32) -> 4 x [Noise ->
QuadraticExpansion -> SFA(32)], ``torch_sfa.stacks.sfa_stack``) and, on held-out
random-walk data (a fresh seed), the best |corr| of an output feature with each
driving-force component (the feature index is the slowness rank, 0 = slowest).
Then eta (Wiskott & Sejnowski 2002) of the input pixels, the driving force and the
features on the training data, the number of features slower than the slowest
non-constant pixel, and the driving-force eta ordering. Prints markdown tables with
the thesis values side by side and writes the eta plots and pixel-eta heat maps.

    python benchmarks/results_sfa_tables.py --task pong --sizes 5,10,20,50
    python benchmarks/results_sfa_tables.py --task pong --sizes 5,10,20 --time-frame
    python benchmarks/results_sfa_tables.py --task cartpole --sizes 30x6,40x8,50x10,100x20

Noise: the first layer (pixels) and the later layers (unit-variance SFA outputs)
have their own std and mode; ``relative`` scales std by the input's RMS std
(``torch_sfa.Noise(relative=True)``), ``absolute`` does not. The first SFA asks for
min(32, pixels) outputs (a 5x5 image has only 25 pixels).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf
from torch import Tensor

from torch_sfa import SFA, Noise, fit, slowness
from torch_sfa.analysis import best_correlations
from torch_sfa.envs import CartPole, Pong, collect
from torch_sfa.experiment.sfa_phase import make_walk
from torch_sfa.stacks import sfa_stack

#: thesis tables: {time_frame: {component: {size: value}}}, and the "Slow Feature Nr" column
THESIS = {
    "pong": {
        False: {
            "ball_x": {5: 0.8664, 10: 0.8823, 20: 0.8878, 50: 0.8933},
            "ball_y": {5: 0.8884, 10: 0.9154, 20: 0.9347, 50: 0.9340},
            "dir_x": {5: 0.2572, 10: 0.2405, 20: 0.2233, 50: 0.2204},
            "dir_y": {5: 0.1675, 10: 0.1298, 20: 0.1075, 50: 0.1053},
            "paddle_y": {5: 0.9072, 10: 0.9241, 20: 0.9309, 50: 0.9329},
        },
        True: {
            "ball_x": {5: 0.9096, 10: 0.8601, 20: 0.7590},
            "ball_y": {5: 0.9423, 10: 0.8963, 20: 0.7903},
            "dir_x": {5: 0.1697, 10: 0.2839, 20: 0.2882},
            "dir_y": {5: 0.2068, 10: 0.2855, 20: 0.3031},
            "paddle_y": {5: 0.962, 10: 0.9595, 20: 0.9492},
        },
    },
    "cartpole": {
        False: {
            "theta": {"30x6": 0.5315, "40x8": 0.4747, "50x10": 0.3200, "100x20": 0.4312},
            "omega": {"30x6": 0.4050, "40x8": 0.3711, "50x10": 0.2612, "100x20": 0.3469},
            "x": {"30x6": 0.5093, "40x8": 0.4952, "50x10": 0.5112, "100x20": 0.3925},
            "v": {"30x6": 0.2785, "40x8": 0.2649, "50x10": 0.1961, "100x20": 0.2581},
        },
        True: {
            "theta": {"30x6": 0.6014, "40x8": 0.5079, "50x10": 0.5305},
            "omega": {"30x6": 0.4565, "40x8": 0.3881, "50x10": 0.4141},
            "x": {"30x6": 0.4707, "40x8": 0.5279, "50x10": 0.4185},
            "v": {"30x6": 0.3172, "40x8": 0.2707, "50x10": 0.3039},
        },
    },
}
THESIS_NR = {
    ("pong", False): {"ball_x": "2", "ball_y": "0", "dir_x": "2", "dir_y": "18", "paddle_y": "1"},
    ("pong", True): {"ball_x": "2", "ball_y": "1", "dir_x": "9", "dir_y": "13", "paddle_y": "0"},
    ("cartpole", False): {"theta": "28-50", "omega": "28-50", "x": "11-27", "v": "7-41"},
    ("cartpole", True): {"theta": "25-34", "omega": "25-34", "x": "4-22", "v": "25-34"},
}
#: thesis: features slower than the slowest non-constant input pixel (section 4.1)
THESIS_SLOWER = {5: "8-9", 10: "8-9", 20: "8-9", 50: "29"}
THESIS_FIG = {
    ("pong", False): {5: "4.1", 10: "4.2", 20: "4.3", 50: "4.4"},
    ("pong", True): {5: "4.5", 10: "4.6", 20: "4.7"},
    ("cartpole", False): {"30x6": "4.11", "40x8": "4.12", "50x10": "4.13", "100x20": "4.14"},
}
CONSTANT_VAR = 1e-10  # relative variance below which a pixel counts as constant


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--task", choices=("pong", "cartpole"), default="pong")
    p.add_argument(
        "--sizes",
        default=None,
        help="comma list; pong: 5,10,20,50 (square), cartpole: 30x6,40x8,50x10,100x20 (WxH)",
    )
    p.add_argument("--time-frame", action="store_true", help="two stacked frames (tables 4.2/4.4)")
    p.add_argument("--envs", type=int, default=64, help="environments collected in parallel")
    p.add_argument("--steps", type=int, default=1500, help="training steps per environment")
    p.add_argument("--test-steps", type=int, default=500, help="held-out steps per environment")
    p.add_argument("--paddle-speed", type=float, default=15.0, help="pong: 15 easy, 5 hard")
    p.add_argument(
        "--noise-first",
        type=float,
        default=0.005,
        help="std of the first Noise layer (with mode 'scaled': times sqrt(pixels))",
    )
    p.add_argument(
        "--noise-first-mode", choices=("scaled", "relative", "absolute"), default="scaled"
    )
    p.add_argument("--noise-later", type=float, default=0.01, help="std of the later Noise layers")
    p.add_argument("--noise-later-mode", choices=("relative", "absolute"), default="relative")
    p.add_argument("--rw-rate", type=float, default=1.0, help="RandomWalk rate")
    p.add_argument("--rw-noise", type=float, default=0.0, help="RandomWalk noise")
    p.add_argument("--rw-retarget", type=float, default=0.2, help="RandomWalk retarget_prob")
    p.add_argument(
        "--aim-prob",
        type=float,
        default=None,
        help="AimedWalk aim_prob: share of approaches the paddle aims at (pong default 0.2; "
        "0 = the plain RandomWalk; cart-pole: must be 0)",
    )
    p.add_argument("--aim-spread", type=float, default=10.0, help="AimedWalk aim_spread (units)")
    p.add_argument("--layers", type=int, default=5)
    p.add_argument("--out-features", type=int, default=32)
    p.add_argument(
        "--corr-over", type=int, default=0, help="correlate only the slowest k outputs (0: all)"
    )
    p.add_argument(
        "--seed", type=int, default=0, help="training seed; held-out data uses seed+1000"
    )
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default="docs/figures", help="folder for the PNGs ('' for none)")
    args = p.parse_args(argv)
    if args.aim_prob is None:
        args.aim_prob = 0.2 if args.task == "pong" else 0.0
    if args.aim_prob and args.task != "pong":
        p.error("--aim-prob: only Pong has a ball to aim at; use 0 for cart-pole")
    return args


def parse_sizes(task: str, text: str | None) -> list:
    if text is None:
        text = "5,10,20,50" if task == "pong" else "30x6,40x8,50x10,100x20"
    out: list = []
    for tok in text.split(","):
        tok = tok.strip()
        if task == "pong":
            out.append(int(tok))
        else:
            w, h = (int(v) for v in tok.lower().split("x"))
            out.append(f"{w}x{h}")
    return out


def make_env(args: argparse.Namespace, size, seed: int):
    if args.task == "pong":
        return Pong(
            args.envs,
            image_size=size,
            paddle_speed=args.paddle_speed,
            time_frame=args.time_frame,
            seed=seed,
        )
    w, h = (int(v) for v in size.split("x"))
    return CartPole(args.envs, width=w, height=h, time_frame=args.time_frame, seed=seed)


def random_walk_data(args: argparse.Namespace, size, seed: int, steps: int):
    env = make_env(args, size, seed)
    walk = {
        "rate": args.rw_rate,
        "noise": args.rw_noise,
        "retarget_prob": args.rw_retarget,
        "aim_prob": args.aim_prob,
        "aim_spread": args.aim_spread,
    }
    got = collect(env, steps, make_walk(OmegaConf.create({"walk": walk}), seed), seed=seed)
    frames, force = got.frames.float(), got.driving_force.float()
    return env, frames, force, got.episode_starts, walk_stats(args, got)


def walk_stats(args: argparse.Namespace, got) -> dict:
    """What the walk fed SFA: episode length, and for Pong hits per episode, the share of
    frames with the ball right of the centre and r(paddle, ball y)."""
    episodes = max(1, int(got.episode_starts.sum()))
    stats = {"ep_len": got.frames.shape[0] * got.frames.shape[1] / episodes}
    if args.task == "pong":
        force = got.driving_force.reshape(-1, got.driving_force.shape[-1]).double()
        stats["hits"] = float(got.rewards.sum()) / episodes
        stats["right"] = float((force[:, 0] > 50).double().mean())
        stats["r_paddle_ball_y"] = float(torch.corrcoef(force[:, [1, 4]].T)[0, 1])
    return stats


def first_noise_std(args: argparse.Namespace, in_features: int) -> float:
    """'scaled': relative std noise_first * sqrt(D), so bigger images (more ways to
    overfit) get more noise; else noise_first as given."""
    if args.noise_first_mode == "scaled":
        return args.noise_first * math.sqrt(in_features)
    return args.noise_first


def build_stack(args: argparse.Namespace, in_features: int) -> torch.nn.Sequential:
    stack = sfa_stack(
        layers=args.layers,
        out_features=args.out_features,
        noise_std=args.noise_later,
        relative_noise=args.noise_later_mode == "relative",
        seed=args.seed,
    )
    stack[0] = Noise(
        first_noise_std(args, in_features),
        relative=args.noise_first_mode != "absolute",
        seed=args.seed,
    )
    stack[1] = SFA(min(args.out_features, in_features))
    return stack


def eta_columns(y: Tensor, starts: Tensor) -> tuple[Tensor, Tensor]:
    """eta per column (0 for constant columns) and the non-constant mask."""
    var = y.reshape(-1, y.shape[-1]).double().var(0, correction=0)
    nonconst = var > CONSTANT_VAR * var.max().clamp(min=1.0)
    _, eta = slowness(y, starts)
    eta = torch.nan_to_num(eta.double(), nan=0.0).where(nonconst, torch.zeros_like(var))
    return eta, nonconst


def run_size(args: argparse.Namespace, size) -> dict:
    t0 = time.perf_counter()
    env, x, d, s, stats = random_walk_data(args, size, args.seed, args.steps)
    _, xt, dt, st, _ = random_walk_data(args, size, args.seed + 1000, args.test_steps)
    t1 = time.perf_counter()
    stack = build_stack(args, x.shape[-1])
    fit(stack, x, episode_starts=s)
    t2 = time.perf_counter()
    with torch.no_grad():
        y_test = stack(xt)
        y_train = stack(x)
    k = args.corr_over or y_test.shape[-1]
    idx, corr = best_correlations(y_test[..., :k], dt)
    eta_px, nonconst = eta_columns(x, s)
    eta_df, _ = eta_columns(d, s)
    eta_y, _ = eta_columns(y_train, s)
    slowest_px = float(eta_px[nonconst].min())
    t3 = time.perf_counter()
    return {
        "size": size,
        "names": env.driving_force_names,
        "shape": env.observation_shape,
        "corr": corr.abs().tolist(),
        "idx": idx.tolist(),
        "eta_px": eta_px,
        "nonconst": nonconst,
        "eta_df": eta_df,
        "eta_y": eta_y,
        "slowest_px": slowest_px,
        "slower": int((eta_y < slowest_px).sum()),
        "noise_first": first_noise_std(args, x.shape[-1]),
        "frames": x.shape[0] * x.shape[1],
        "test_frames": xt.shape[0] * xt.shape[1],
        "walk": stats,
        "t_collect": t1 - t0,
        "t_fit": t2 - t1,
        "t_total": t3 - t0,
    }


def fmt_size(task: str, size) -> str:
    return f"{size}x{size}" if task == "pong" else str(size)


def print_tables(args: argparse.Namespace, results: list[dict]) -> None:
    task, tf = args.task, args.time_frame
    thesis = THESIS[task][tf]
    nr = THESIS_NR[(task, tf)]
    names = results[0]["names"]
    sizes = [r["size"] for r in results]
    title = {
        ("pong", False): "Table 4.1 (Pong, no time frame)",
        ("pong", True): "Table 4.2 (Pong, with time frame)",
        ("cartpole", False): "Table 4.3 (cart-pole, no time frame)",
        ("cartpole", True): "Table 4.4 (cart-pole, with time frame)",
    }[(task, tf)]
    print(f"\n### {title}: best |corr| on held-out data, ours (thesis) [our feature nr]\n")
    head = (
        "| parameter | " + " | ".join(fmt_size(task, z) for z in sizes) + " | thesis feature nr |"
    )
    print(head)
    print("|" + "---|" * (len(sizes) + 2))
    for j, name in enumerate(names):
        cells = []
        for r in results:
            th = thesis.get(name, {}).get(r["size"])
            ths = f"{th:.3f}" if th is not None else "-"
            mark = ""
            if th is not None and name in ("ball_x", "ball_y", "paddle_y"):
                mark = " ok" if r["corr"][j] >= th else " BELOW"
            cells.append(f"{r['corr'][j]:.3f} ({ths}) [{r['idx'][j]}]{mark}")
        print(f"| {name} | " + " | ".join(cells) + f" | {nr.get(name, '-')} |")

    print("\n### Slowness (eta on the training data)\n")
    print(
        "| size | non-constant pixels | slowest pixel eta | features slower than it "
        "(thesis) | feature eta 0/1/2 | driving-force eta | order (slowest first) |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in results:
        df = " ".join(f"{n}={v:.2f}" for n, v in zip(names, r["eta_df"].tolist(), strict=True))
        order = " < ".join(names[i] for i in torch.argsort(r["eta_df"]).tolist())
        ey = "/".join(f"{v:.2f}" for v in r["eta_y"][:3].tolist())
        th = THESIS_SLOWER.get(r["size"], "-") if task == "pong" and not tf else "-"
        print(
            f"| {fmt_size(task, r['size'])} | {int(r['nonconst'].sum())}/{r['nonconst'].numel()}"
            f" | {r['slowest_px']:.2f} | {r['slower']} ({th}) | {ey} | {df} | {order} |"
        )
    if task == "pong":
        print("\nthesis order: ball_y < paddle_y < ball_x < dir_y < dir_x")

    print(f"\n### Run time (this machine, torch threads = {args.threads})\n")
    print(
        "| size | first-layer noise std (relative) | train frames | held-out frames "
        "| mean episode length | collect s | fit s | total s |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        print(
            f"| {fmt_size(task, r['size'])} | {r['noise_first']:.4g} | {r['frames']} | "
            f"{r['test_frames']} | "
            f"{r['walk']['ep_len']:.1f} | {r['t_collect']:.1f} | {r['t_fit']:.1f} | "
            f"{r['t_total']:.1f} |"
        )
    if task == "pong":
        w = results[0]["walk"]  # the walk and the physics do not depend on the image size
        print(
            f"\ntraining walk: {w['hits']:.2f} hits per episode, ball right of the centre in "
            f"{100 * w['right']:.1f}% of the frames, r(paddle, ball y) = {w['r_paddle_ball_y']:.3f}"
        )


def plot_eta(args: argparse.Namespace, r: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    px = torch.sort(r["eta_px"][r["nonconst"]]).values.numpy()
    ax.plot(range(len(px)), px, ".", ms=3, color="tab:gray", label="input pixels (non-constant)")
    ey = r["eta_y"].numpy()
    ax.plot(range(len(ey)), ey, "o-", ms=3, color="tab:blue", label="SFA output features")
    ax.axhline(r["slowest_px"], color="tab:gray", ls=":", lw=1)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"][1:]
    for (n, v), c in zip(zip(r["names"], r["eta_df"].tolist(), strict=True), colors, strict=False):
        ax.axhline(v, color=c, ls="--", lw=1, label=f"driving force {n}")
    ax.set_yscale("log")
    ax.set_xlabel("index (sorted by eta for pixels, slowness rank for features)")
    ax.set_ylabel("eta (T = mean episode length)")
    tf = " with time frame" if args.time_frame else ""
    fig_nr = THESIS_FIG.get((args.task, args.time_frame), {}).get(r["size"])
    ref = f" (thesis fig. {fig_nr})" if fig_nr else ""
    name = "Pong" if args.task == "pong" else "cart-pole"
    ax.set_title(
        f"Slowness, {name} {fmt_size(args.task, r['size'])}{tf}{ref}: "
        f"{r['slower']} features slower than the slowest pixel"
    )
    ax.title.set_fontsize(9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_heatmaps(args: argparse.Namespace, results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(results)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.4 if args.task == "pong" else 1.8))
    axes = [axes] if n == 1 else list(axes)
    for ax, r in zip(axes, results, strict=True):
        shape = r["shape"]
        img = r["eta_px"].reshape(shape).numpy()
        if len(shape) == 3:  # time frame: show the current frame
            img = img[-1]
        im = ax.imshow(img, cmap="hot", interpolation="nearest")
        ax.set_title(f"{fmt_size(args.task, r['size'])}", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    fig.suptitle(
        "eta of each input pixel (constant pixels: 0)"
        + (" (thesis fig. 4.8)" if args.task == "pong" else ""),
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    sizes = parse_sizes(args.task, args.sizes)
    print(
        f"task={args.task} time_frame={args.time_frame} sizes={sizes} envs={args.envs} "
        f"steps={args.steps} test_steps={args.test_steps} seed={args.seed}\n"
        f"noise first={args.noise_first} ({args.noise_first_mode}) later={args.noise_later} "
        f"({args.noise_later_mode}); RandomWalk(rate={args.rw_rate}, noise={args.rw_noise}, "
        f"retarget_prob={args.rw_retarget}); AimedWalk(aim_prob={args.aim_prob}, "
        f"aim_spread={args.aim_spread}); corr over "
        f"{'all' if not args.corr_over else f'the slowest {args.corr_over}'} outputs"
    )
    results = []
    start = time.perf_counter()
    for size in sizes:
        r = run_size(args, size)
        print(
            f"  {fmt_size(args.task, size)}: "
            + " ".join(f"{n}={c:.3f}" for n, c in zip(r["names"], r["corr"], strict=True))
            + f"  ({r['t_total']:.1f} s)",
            flush=True,
        )
        results.append(r)
    print_tables(args, results)
    print(f"\ntotal wall time {time.perf_counter() - start:.1f} s")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        tag = f"{args.task}{'_tf' if args.time_frame else ''}"
        for r in results:
            plot_eta(args, r, out / f"eta_{tag}_{fmt_size(args.task, r['size'])}.png")
        plot_heatmaps(args, results, out / f"eta_heatmap_{tag}.png")
        print(f"figures written to {out}/ (eta_{tag}_*.png, eta_heatmap_{tag}.png)")


if __name__ == "__main__":
    main()

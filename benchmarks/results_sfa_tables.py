"""Thesis tables 4.1-4.4 and figures 4.1-4.8, 4.11-4.14: SFA on random-walk frames.

The SFA phase of ``train.py``, size by size, through the library: compose the real config
(``conf/``, the task's defaults, every option below an override of it), ``build`` it, and
run the pieces of ``sfa_phase.run_sfa_phase``: ``experiment_walk_data`` (training data, tag
"collect"; fresh data, tag "analysis") -> ``fit_stack`` -> ``experiment_policy_features``.
So ``--seed 0`` measures what ``python train.py task=pong seed=0`` measures in its SFA
phase. Per size it prints the best |corr| of an
output with each driving-force component on the fresh data (the feature index is the
slowness rank, 0 = slowest), eta (Wiskott & Sejnowski 2002) of the inputs, the driving
force and the outputs on the training data, and how many outputs are slower than the
slowest non-constant input, beside the thesis's values
(``torch_sfa.experiment.thesis_reference``); then it writes the eta plots and heat maps.

    python benchmarks/results_sfa_tables.py --task pong --sizes 5,10,20,50
    python benchmarks/results_sfa_tables.py --task pong --sizes 5,10,20 --time-frame
    python benchmarks/results_sfa_tables.py --task cartpole --sizes 30x6,40x8,50x10,100x20
    python benchmarks/results_sfa_tables.py --task pong --sizes 10 features.stack.degree=3

Options left at their default keep the config's value; trailing ``key=value`` arguments
are further overrides, as on train.py's command line (importing ``torch_sfa.experiment``
registers the config schemas). The numbers in docs/results_sfa.md were printed by this
script's earlier, standalone version, whose data seeds were ``seed`` and ``seed + 1000``
instead of train.py's derived ones (and which had a ``--corr-over`` option, gone with it):
with those seeds this version prints the same tables.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

from torch_sfa import Noise
from torch_sfa.errors import ConfigError
from torch_sfa.experiment import Experiment, build
from torch_sfa.experiment import thesis_reference as ref
from torch_sfa.experiment.sfa_phase import (
    Data,
    SfaAnalysis,
    experiment_policy_features,
    experiment_walk_data,
    fit_stack,
    make_stack,
)

ROOT = Path(__file__).resolve().parents[1]
TASKS = sorted(p.stem for p in (ROOT / "conf" / "task").glob("*.yaml"))
RELATIVE = {"scaled": "total", "relative": "feature", "absolute": "none"}

#: option -> config key (value given as is)
KEYS = {
    "envs": "collect.envs",
    "paddle_speed": "task.paddle_speed",
    "noise_first": "features.stack.input_noise_std",
    "noise_later": "features.stack.noise_std",
    "rw_rate": "task.walk.rate",
    "rw_noise": "task.walk.noise",
    "rw_retarget": "task.walk.retarget_prob",
    "aim_prob": "task.walk.aim_prob",
    "aim_spread": "task.walk.aim_spread",
    "layers": "features.stack.layers",
    "out_features": "features.stack.out_features",
    "seed": "seed",
    "threads": "threads",
}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--task", choices=TASKS, default="pong", help="the config's task group")
    p.add_argument("--sizes", help="comma list; pong: 5,10,20,50 (sides), cartpole: 30x6,... (WxH)")
    p.add_argument("--time-frame", action="store_true", help="two stacked frames (tables 4.2/4.4)")
    p.add_argument("--envs", type=int, help="collect.envs")
    p.add_argument("--steps", type=int, help="steps per env: collect.frames = steps x envs")
    p.add_argument("--test-steps", type=int, help="fresh steps per env: analysis.frames")
    p.add_argument("--paddle-speed", type=float, help="task.paddle_speed (pong: 15 easy, 5 hard)")
    p.add_argument("--noise-first", type=float, help="features.stack.input_noise_std")
    p.add_argument(
        "--noise-first-mode",
        choices=tuple(RELATIVE),
        help="features.stack.input_noise_relative: scaled = total (std x sqrt(pixels) x the "
        "pixel RMS std), relative = feature, absolute = none",
    )
    p.add_argument("--noise-later", type=float, help="features.stack.noise_std")
    p.add_argument("--noise-later-mode", choices=("relative", "absolute"))
    p.add_argument("--rw-rate", type=float, help="task.walk.rate")
    p.add_argument("--rw-noise", type=float, help="task.walk.noise")
    p.add_argument("--rw-retarget", type=float, help="task.walk.retarget_prob")
    p.add_argument(
        "--aim-prob",
        type=float,
        help="task.walk.aim_prob (pong: balls returned, cartpole: episodes held; 0: plain)",
    )
    p.add_argument(
        "--aim-spread",
        type=float,
        help="task.walk.aim_spread (pong: aim offset in units, cartpole: the push)",
    )
    p.add_argument("--layers", type=int, help="features.stack.layers")
    p.add_argument("--out-features", type=int, help="features.stack.out_features")
    p.add_argument("--seed", type=int, help="seed (data, noise and walks derive from it)")
    p.add_argument("--threads", type=int, help="threads (torch CPU threads)")
    p.add_argument("--out", default="docs/figures", help="folder for the PNGs ('' for none)")
    p.add_argument("overrides", nargs="*", help="further config overrides (key=value)")
    return p.parse_args(argv)


def overrides_of(args: argparse.Namespace) -> list[str]:
    """The config overrides the options stand for (the trailing ones last)."""
    out = [f"task={args.task}", "logging.progress=false", f"paths.output_dir={Path.cwd()}"]
    given = {key: getattr(args, opt) for opt, key in KEYS.items()}
    out += [f"{key}={value}" for key, value in given.items() if value is not None]
    if args.time_frame:
        out.append("task.time_frame=true")
    if args.noise_first_mode:
        out.append(f"features.stack.input_noise_relative={RELATIVE[args.noise_first_mode]}")
    if args.noise_later_mode:
        out.append(f"features.stack.noise_relative={RELATIVE[args.noise_later_mode]}")
    return out + list(args.overrides)


def compose_config(overrides: list[str]) -> DictConfig:
    """The config ``train.py`` would run with these overrides."""
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=overrides)


def size_overrides(task: str, size: int | str) -> list[str]:
    if task == "pong":
        return [f"task.image_size={size}"]
    w, h = str(size).lower().split("x")
    return [f"task.width={int(w)}", f"task.height={int(h)}"]


def parse_sizes(task: str, text: str | None) -> list[int | str]:
    """``--sizes`` (default: the thesis table's sizes) as the reference tables key them."""
    if text is None:
        return ref.sizes(task)
    if task == "pong":
        return [int(tok) for tok in text.split(",")]
    pairs = [tok.strip().lower().split("x") for tok in text.split(",")]
    return [f"{int(w)}x{int(h)}" for w, h in pairs]


def frames_overrides(args: argparse.Namespace, cfg: DictConfig) -> list[str]:
    """``--steps`` / ``--test-steps`` are per environment; the config counts all frames."""
    out = []
    if args.steps is not None:
        out.append(f"collect.frames={args.steps * cfg.collect.envs}")
    if args.test_steps is not None:
        out.append(f"analysis.frames={args.test_steps * cfg.collect.envs}")
    return out


@dataclass
class SizeResult:
    """What one image size gave."""

    size: int | str
    shape: tuple[int, ...]  # frame shape, for the heat map
    analysis: SfaAnalysis
    test_frames: int
    walk: dict[str, float]
    noise_first: float | None  # the first Noise layer's std relative to the pixel RMS std
    t_collect: float
    t_fit: float
    t_total: float

    def corr(self, name: str) -> tuple[float, int]:
        c = self.analysis.correlation[name]
        return abs(float(c["corr"])), int(c["feature"])

    @property
    def slower(self) -> int:
        return int((self.analysis.eta_features < self.analysis.eta_input_min).sum())


def walk_stats(task: Any, data: Data) -> dict[str, float]:
    """What the walk fed SFA: episode length, and for Pong the hits per episode (reversals of
    the ball from left to right within an episode; a hit that ends its episode, the 10th,
    is not seen), the share of frames with the ball right of the centre and
    r(paddle, ball y)."""
    episodes = max(1, int(data.starts.sum()))
    stats = {"ep_len": data.starts.numel() / episodes}
    if task.name == "pong":
        df = data.driving_force.double()
        col = {name: i for i, name in enumerate(task.driving_force_names)}
        dir_x = df[..., col["dir_x"]]
        hits = (dir_x[:, :-1] < 0) & (dir_x[:, 1:] > 0) & ~data.starts[:, 1:]
        flat = df.reshape(-1, df.shape[-1])
        stats["hits"] = float(hits.sum()) / episodes
        stats["right"] = float((flat[:, col["ball_x"]] > 50).double().mean())
        pair = flat[:, [col["paddle_y"], col["ball_y"]]].T
        stats["r_paddle_ball_y"] = float(torch.corrcoef(pair)[0, 1])
    return stats


def first_noise_std(stack: Any, inputs: int) -> float | None:
    """The first layer's noise std as a multiple of the pixels' RMS std (None: no Noise)."""
    first = stack[0] if isinstance(stack, torch.nn.Sequential) and len(stack) else None
    if not isinstance(first, Noise):
        return None
    return first.std * math.sqrt(inputs) if first.relative == "total" else first.std


def run_size(exp: Experiment, size: int | str) -> SizeResult:
    """The SFA phase of ``train.py`` on one config: collect, fit, analyse."""
    t0 = time.perf_counter()
    train = experiment_walk_data(exp, "collect")
    fresh = experiment_walk_data(exp, "analysis")
    t1 = time.perf_counter()
    stack = make_stack(exp).to(exp.device)
    fit_seconds = fit_stack(stack, train)
    _, analysis = experiment_policy_features(exp, stack, train, fresh, fit_seconds)
    t2 = time.perf_counter()
    return SizeResult(
        size=size,
        shape=exp.task.frame_shape,
        analysis=analysis,
        test_frames=fresh.starts.numel(),
        walk=walk_stats(exp.task, train),
        noise_first=first_noise_std(stack, train.inputs.shape[-1]),
        t_collect=t1 - t0,
        t_fit=fit_seconds,
        t_total=t2 - t0,
    )


def fmt_size(task: str, size: int | str) -> str:
    return f"{size}x{size}" if task == "pong" else str(size)


def print_tables(exp: Experiment, results: list[SizeResult]) -> None:
    task, tf = exp.task.name, exp.task.time_frame
    thesis = ref.CORRELATION.get((task, tf), {})
    nr = ref.FEATURE_NR.get((task, tf), {})
    names = exp.task.driving_force_names
    table = ref.TABLE.get((task, tf))
    kind = f"{'Pong' if task == 'pong' else 'cart-pole'}, {'with' if tf else 'no'} time frame"
    title = f"Table {table} ({kind})" if table else kind
    print(f"\n### {title}: best |corr| on held-out data, ours (thesis) [our feature nr]\n")
    sizes = " | ".join(fmt_size(task, r.size) for r in results)
    print(f"| parameter | {sizes} | thesis feature nr |")
    print("|" + "---|" * (len(results) + 2))
    for name in names:
        cells = []
        for r in results:
            corr, idx = r.corr(name)
            th = thesis.get(name, {}).get(r.size)
            mark = ""
            if th is not None and name in ("ball_x", "ball_y", "paddle_y"):
                mark = " ok" if corr >= th else " BELOW"
            cells.append(f"{corr:.3f} ({'-' if th is None else f'{th:.3f}'}) [{idx}]{mark}")
        print(f"| {name} | " + " | ".join(cells) + f" | {nr.get(name, '-')} |")

    print("\n### Slowness (eta on the training data)\n")
    print(
        "| size | non-constant pixels | slowest pixel eta | features slower than it "
        "(thesis) | feature eta 0/1/2 | driving-force eta | order (slowest first) |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in results:
        a = r.analysis
        eta_df = a.eta_driving_force
        df = " ".join(f"{n}={eta_df[n]:.2f}" for n in names)
        order = " < ".join(sorted(names, key=lambda n: eta_df[n]))
        ey = "/".join(f"{v:.2f}" for v in a.eta_features[:3].tolist())
        th = ref.SLOWER_THAN_INPUTS.get(r.size, "-") if task == "pong" and not tf else "-"
        print(
            f"| {fmt_size(task, r.size)} | {int(a.input_nonconst.sum())}/{a.input_nonconst.numel()}"
            f" | {a.eta_input_min:.2f} | {r.slower} ({th}) | {ey} | {df} | {order} |"
        )
    if task == "pong":
        print(f"\nthesis order: {' < '.join(ref.PONG_ETA_ORDER)}")

    print(f"\n### Run time (this machine, torch threads = {torch.get_num_threads()})\n")
    print(
        "| size | first-layer noise std (relative) | train frames | held-out frames "
        "| mean episode length | collect s | fit s | total s |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        noise = "-" if r.noise_first is None else f"{r.noise_first:.4g}"
        print(
            f"| {fmt_size(task, r.size)} | {noise} | {r.analysis.frames_collected} | "
            f"{r.test_frames} | {r.walk['ep_len']:.1f} | {r.t_collect:.1f} | {r.t_fit:.1f} | "
            f"{r.t_total:.1f} |"
        )
    if task == "pong":
        w = results[0].walk  # the walk and the physics do not depend on the image size
        print(
            f"\ntraining walk: {w['hits']:.2f} hits per episode, ball right of the centre in "
            f"{100 * w['right']:.1f}% of the frames, r(paddle, ball y) = {w['r_paddle_ball_y']:.3f}"
        )


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_eta(exp: Experiment, r: SizeResult, path: Path) -> None:
    """Sorted eta of the non-constant inputs, eta of the outputs, driving force as lines."""
    plt = _pyplot()
    a, task, tf = r.analysis, exp.task.name, exp.task.time_frame
    fig, ax = plt.subplots(figsize=(7, 4.2))
    px = torch.sort(a.eta_inputs[a.input_nonconst]).values.numpy()
    ax.plot(range(len(px)), px, ".", ms=3, color="tab:gray", label="input pixels (non-constant)")
    ey = a.eta_features.numpy()
    ax.plot(range(len(ey)), ey, "o-", ms=3, color="tab:blue", label="SFA output features")
    ax.axhline(a.eta_input_min, color="tab:gray", ls=":", lw=1)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"][1:]
    for (n, v), c in zip(a.eta_driving_force.items(), colors, strict=False):
        ax.axhline(v, color=c, ls="--", lw=1, label=f"driving force {n}")
    ax.set_yscale("log")
    ax.set_xlabel("index (sorted by eta for pixels, slowness rank for features)")
    ax.set_ylabel("eta (T = mean episode length)")
    fig_nr = ref.ETA_FIGURE.get((task, tf), {}).get(r.size)
    name = "Pong" if task == "pong" else "cart-pole"
    ax.set_title(
        f"Slowness, {name} {fmt_size(task, r.size)}{' with time frame' if tf else ''}"
        f"{f' (thesis fig. {fig_nr})' if fig_nr else ''}: "
        f"{r.slower} features slower than the slowest pixel"
    )
    ax.title.set_fontsize(9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_heatmaps(exp: Experiment, results: list[SizeResult], path: Path) -> None:
    """eta of every pixel (the current frame with a time frame), one panel per size."""
    plt = _pyplot()
    task, n = exp.task.name, len(results)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.4 if task == "pong" else 1.8))
    axes = [axes] if n == 1 else list(axes)
    for ax, r in zip(axes, results, strict=True):
        img = r.analysis.eta_pixels.reshape(r.shape).numpy()
        im = ax.imshow(img[-1] if img.ndim == 3 else img, cmap="hot", interpolation="nearest")
        ax.set_title(fmt_size(task, r.size), fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    thesis = f" (thesis fig. {ref.HEATMAP_FIGURE})" if task == "pong" else ""
    fig.suptitle(f"eta of each input pixel (constant pixels: 0){thesis}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_all(exp: Experiment, results: list[SizeResult], out: Path, group: str) -> None:
    """The PNGs, named by the task's config group (``pong``, ``pong_hard``, ``cartpole``)."""
    out.mkdir(parents=True, exist_ok=True)
    task = exp.task.name
    tag = f"{group}{'_tf' if exp.task.time_frame else ''}"
    for r in results:
        plot_eta(exp, r, out / f"eta_{tag}_{fmt_size(task, r.size)}.png")
    plot_heatmaps(exp, results, out / f"eta_heatmap_{tag}.png")
    print(f"figures written to {out}/ (eta_{tag}_*.png, eta_heatmap_{tag}.png)")


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    overrides = overrides_of(args)
    try:
        base = compose_config(overrides)
        overrides += frames_overrides(args, base)
        task = str(base.task.name)
        sizes = parse_sizes(task, args.sizes)
        exps = [build(compose_config(overrides + size_overrides(task, z))) for z in sizes]
    except ConfigError as err:
        sys.exit(f"results_sfa_tables: {err}")
    exp = exps[0]
    torch.set_num_threads(exp.threads)
    cfg = exp.config
    print(
        f"overrides: {' '.join(overrides[3:]) or '(none)'}\n"
        f"task={args.task} time_frame={exp.task.time_frame} sizes={sizes} "
        f"collect.envs={exp.collect.envs} collect.frames={exp.collect.frames} "
        f"analysis.frames={exp.analysis.frames} seed={exp.seed} threads={exp.threads}\n"
        f"task.walk={cfg['task']['walk']}\nfeatures={cfg['features']['name']} "
        f"stack={cfg['features']['stack']}"
    )
    results = []
    start = time.perf_counter()
    for size, e in zip(sizes, exps, strict=True):
        r = run_size(e, size)
        corr = " ".join(f"{n}={r.corr(n)[0]:.3f}" for n in e.task.driving_force_names)
        print(f"  {fmt_size(task, size)}: {corr}  ({r.t_total:.1f} s)", flush=True)
        results.append(r)
    print_tables(exp, results)
    print(f"\ntotal wall time {time.perf_counter() - start:.1f} s")
    if args.out:
        plot_all(exp, results, Path(args.out), args.task)


if __name__ == "__main__":
    main()

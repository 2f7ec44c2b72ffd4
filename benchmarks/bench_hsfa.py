"""Hierarchical SFA (`torch_sfa.hsfa_stack`): forward speed, and fit, speed and quality
beside MDP 3.6's hinet network of the same plan on the same Pong frames.

    python benchmarks/bench_hsfa.py [--device cpu|cuda] [--threads N]
    python benchmarks/bench_hsfa.py --mdp-python /tmp/mdp-venv/bin/python

    # MDP 3.6 needs numpy < 1.24, hence its own venv (never a dependency of the package):
    python3 -m venv /tmp/mdp-venv
    /tmp/mdp-venv/bin/pip install numpy==1.23.5 'scipy<1.12' mdp==3.6

1. Forward speed: frames/s of an hsfa_stack fitted on ``--fit-frames`` Pong frames (the
   speed does not depend on the fit), eval mode under ``torch.inference_mode``, median of
   ``--repeats``, per ``--sizes`` side, on ``(--batch, D)`` flat frames and on the rollout
   batch ``(100, D)`` (100 single frames), with all torch threads and with ``--threads``.
2. Beside MDP (``--compare-size``, default 100x100): ``--envs`` x ``--steps`` training frames
   (tag "collect") and ``--test-steps`` held-out frames per env (tag "analysis") of
   ``train.py task=pong`` (``--aim-prob 0.3``: the walk of ``experiment=hsfa_large``).
   Ours: hsfa_stack; MDP: per level of `hsfa_plan` a
   ``Rectangular2dSwitchboard`` and a ``CloneLayer`` of a ``FlowNode`` (noise, SFANode
   (reduce), CutoffNode, noise, QuadraticExpansionNode, SFANode(out), CutoffNode), then
   the flat top (a CutoffNode after each SFANode but the last, as our nn.Hardtanh). MDP's fields
   must tile the grid exactly, hence ``SETTINGS`` (10 px fields at 5, then 3 cells at 2:
   100 -> 19 -> 9 -> 4). Our noise is relative; MDP's NormalNoiseNode gets the same
   absolute std (``input_noise_std`` x the RMS pixel std of the training frames, then
   ``noise_std``: the later inputs are unit-variance SFA outputs) and is made the identity
   after training (MDP adds noise in execute too; ours is off in eval mode). MDP's SFANodes
   use ``rank_deficit_method="auto"`` (its PCA solver: some field covariances are rank
   deficient). Episode restarts cut the sequences as in a run: ours gets the walk's
   ``episode_starts``, MDP one chunk per episode segment of each env (single frames left
   out: MDP needs two per chunk). The fields of the two switchboards are checked equal
   first (`switchboard_check`). Printed: fit seconds, forward frames/s on
   the held-out frames and the best |corr| of the 8 slowest outputs with ball_x, ball_y and
   paddle_y on them, both sides, measured in one run. Without ``--mdp-python`` only our
   column is printed. ``--top-lags`` (default 10,20,40, among the ``--top-lag-outputs`` 8
   slowest; '' none) adds our network with its last SFA breaking ties by those lagged
   covariances (hsfa_stack's ``top_lags``), its own column and ratios. ``--levels`` also
   fits the pooled `stack` with float64 sums (as MDP's) and prints it against MDP level by
   level: the same-column
   |corr| of each level's held-out outputs and the largest difference of each SFA layer's
   training delta values (`level_rows`).

OMP_WAIT_POLICY defaults to PASSIVE (see bench_layers.py), THP_MEM_ALLOC_ENABLE to 1 (see
train.py). For the forward speed, run it as train.py runs, under libgomp's default policy
(spin a while, then sleep): ``OMP_WAIT_POLICY=default python benchmarks/bench_hsfa.py
...`` (the script then leaves the variable unset), or with ``ACTIVE``. A forward is
hundreds of short parallel ops, and a sleeping (PASSIVE) OpenMP thread wakes too late
for each of them: PASSIVE halves the 2-thread speed on this machine (docs/results.md).
"""

from __future__ import annotations

import argparse
import inspect
import itertools
import json
import math
import os
import statistics
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path

# before torch starts OpenMP; "default": libgomp's own policy, as train.py runs
LIBGOMP_DEFAULT = os.environ.get("OMP_WAIT_POLICY", "").lower() == "default"
if LIBGOMP_DEFAULT:
    del os.environ["OMP_WAIT_POLICY"]
else:
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("THP_MEM_ALLOC_ENABLE", "1")  # huge pages, as train.py (see there)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench_layers, _mdp

import numpy as np  # noqa: E402
import torch  # noqa: E402
from _mdp import run_mdp  # noqa: E402
from bench_layers import timed  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402

import torch_sfa as ts  # noqa: E402
from torch_sfa.experiment import build  # noqa: E402
from torch_sfa.experiment.sfa_phase import Data, experiment_walk_data  # noqa: E402
from torch_sfa.hsfa import LEVEL_FEATURES, HsfaLevel, hsfa_plan  # noqa: E402
from torch_sfa.layers import JoinFields  # noqa: E402
from torch_sfa.layers.fields import Switchboard  # noqa: E402

if LIBGOMP_DEFAULT:  # bench_layers sets PASSIVE when unset; torch's OpenMP has read it already
    os.environ.pop("OMP_WAIT_POLICY", None)  # so the header and the MDP child say "default"

CONF = Path(__file__).resolve().parents[1] / "conf"
#: hsfa settings whose fields tile the grid exactly (MDP's switchboard needs it) at 100x100
SETTINGS = {"field": 10, "stride": 5, "level_field": 3, "level_stride": 2}
#: hsfa_stack's defaults that the MDP network copies (they are left at their defaults here)
DEFAULTS = {
    name: inspect.signature(ts.hsfa_stack).parameters[name].default
    for name in ("input_noise_std", "noise_std", "out_features", "top_layers", "degree", "cutoff")
}
FORCES = ("ball_x", "ball_y", "paddle_y")
SLOWEST = 8


def pong(
    size: int, envs: int, frames: int, tag: str, seed: int = 0, aim_prob: float | None = None
) -> Data:
    """``frames`` random-walk frames of ``train.py task=pong task.image_size=size`` from
    ``envs`` envs, tag "collect" (training) or "analysis" (held out), as a run draws them;
    ``aim_prob``: ``task.walk.aim_prob`` (None: the task's default)."""
    overrides = ["task=pong", f"task.image_size={size}", f"collect.envs={envs}", f"seed={seed}"]
    if aim_prob is not None:
        overrides.append(f"task.walk.aim_prob={aim_prob}")
    overrides.append(f"paths.output_dir={tempfile.gettempdir()}")  # nothing is written
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    return experiment_walk_data(build(cfg), tag, frames)


def stack(
    size: int,
    device: torch.device,
    weights: str = "pooled",
    matmul_dtype: str = "float32",
    **tie_break: object,
) -> torch.nn.Sequential:
    """The benchmarked hsfa_stack for size x size frames (seed 0, SETTINGS; ``weights``:
    hsfa_stack's field SFAs, "pooled" being MDP's CloneLayer network; ``--levels`` takes
    float64 chunk products, as MDP's numpy sums, to compare its levels to float precision;
    ``tie_break``: ``top_lags`` and ``top_lag_outputs``)."""
    net = ts.hsfa_stack(
        (size, size), seed=0, weights=weights, matmul_dtype=matmul_dtype, **SETTINGS, **tie_break
    )
    return net.to(device)


def median_seconds(device: torch.device, f: Callable[[], object], repeats: int) -> float:
    """Median seconds of ``repeats`` calls of f() after one warm-up call."""
    f()
    return statistics.median(timed(device, f) for _ in range(repeats))


def forward_fps(model: torch.nn.Module, x: torch.Tensor, repeats: int) -> float:
    """Frames/s of the eval-mode forward of ``x`` (..., D), median of ``repeats``."""
    model.eval()
    with torch.inference_mode():
        t = median_seconds(x.device, lambda: model(x), repeats)
    return math.prod(x.shape[:-1]) / t


def speed_rows(args: argparse.Namespace, device: torch.device) -> list[list[str]]:
    """Table rows (size, threads, batch, frames/s) of the forward of fitted stacks."""
    rows = []
    default = torch.get_num_threads()
    threads = sorted({default, args.threads or default}) if device.type == "cpu" else [default]
    for size in args.sizes:
        train = pong(size, 10, args.fit_frames, "collect").inputs.to(device)
        model = ts.fit(stack(size, device, args.weights), train)
        test = pong(size, 10, max(args.batch, 100), "analysis").inputs.to(device)
        flat = test.reshape(-1, test.shape[-1])
        for n in threads:
            torch.set_num_threads(n)
            for batch in (args.batch, 100):
                fps = forward_fps(model, flat[:batch], args.repeats)
                name = f"{batch} x {size * size}" + (" (rollout)" if batch == 100 else "")
                rows.append([f"{size}x{size}", str(n), name, f"{fps:,.0f}"])
        torch.set_num_threads(default)
        del train, test, flat, model
    return rows


SWITCHBOARD_SCRIPT = """
import json, sys
import numpy as np
import mdp
(h, w, c), (fh, fw), (sh, sw) = json.loads(sys.argv[2])
sb = mdp.hinet.Rectangular2dSwitchboard(
    in_channels_xy=(w, h), field_channels_xy=(fw, fh), field_spacing_xy=(sw, sh),
    in_channel_dim=c)
x = np.arange(h * w * c, dtype="float64")[None]
np.save(sys.argv[1] + "/fields.npy", sb.execute(x).reshape(sb.output_channels, -1))
"""


def switchboard_check(python: str) -> str:
    """Whether MDP's Rectangular2dSwitchboard(in_channels_xy=(W, H), in_channel_dim=C) cuts
    the same fields as our Switchboard((H, W, C)) from a (H, W, C) channels-last frame:
    field i the same pixels (as a set), on a 7x9x2 grid with 3x5 fields at strides 2, 4."""
    grid, field, stride = (7, 9, 2), (3, 5), (2, 4)
    ours = Switchboard(grid, field, stride)(torch.arange(126, dtype=torch.float64)[None])
    ours = ours[:, 0].numpy()
    _, out = run_mdp(
        python, SWITCHBOARD_SCRIPT, {}, [json.dumps([grid, field, stride])], ["fields"]
    )
    mdp = out["fields"]
    if mdp.shape != ours.shape or not (np.sort(mdp, 1) == np.sort(ours, 1)).all():
        raise AssertionError(f"MDP's switchboard cuts other fields:\n{mdp}\nours:\n{ours}")
    order = "same order" if (mdp == ours).all() else "other order inside a field"
    return f"same {len(ours)} fields of {ours.shape[1]} values, {order}"


MDP_SCRIPT = """
import json, sys, time
import numpy as np
import mdp
folder, cfg = sys.argv[1], json.loads(sys.argv[2])
np.random.seed(0)
train = np.load(folder + "/train.npy").astype("float64")  # (envs, T, D)
starts = np.load(folder + "/starts.npy")  # (envs, T): a chunk per episode segment
chunks = [c for x, s in zip(train, starts) for c in np.split(x, np.flatnonzero(s[1:]) + 1)]
single = sum(len(c) == 1 for c in chunks)
chunks = [c for c in chunks if len(c) > 1]
test = np.load(folder + "/test.npy").astype("float64")
noise = lambda std, d=None: mdp.nodes.NormalNoiseNode(noise_args=(0, std), input_dim=d)
sfa = lambda k: mdp.nodes.SFANode(output_dim=k, rank_deficit_method="auto")
quad = mdp.nodes.QuadraticExpansionNode
bound = cfg["cutoff"]  # our nn.Hardtanh after every SFA but the last
cut = lambda: [mdp.nodes.CutoffNode(lower_bound=-bound, upper_bound=bound)] if bound else []
nodes, std = [], cfg["input_std"]
for lv in cfg["levels"]:
    (h, w, c), (fh, fw), s = lv["in_grid"], lv["field"], lv["stride"]
    sb = mdp.hinet.Rectangular2dSwitchboard(
        in_channels_xy=(w, h), field_channels_xy=(fw, fh), field_spacing_xy=(s, s),
        in_channel_dim=c)
    block = [noise(std, fh * fw * c), sfa(lv["reduce"]), *cut(), noise(cfg["std"]), quad()]
    block += [sfa(lv["out"]), *cut()]
    nodes += [sb, mdp.hinet.CloneLayer(mdp.hinet.FlowNode(mdp.Flow(block)), sb.output_channels)]
    std = cfg["std"]
nodes += [noise(std), sfa(cfg["out"])]
for _ in range(cfg["top_layers"] - 1):
    nodes += [*cut(), noise(std), quad(), sfa(cfg["out"])]
flow = mdp.Flow(nodes)
t0 = time.perf_counter()
flow.train([chunks] * len(nodes))
fit = time.perf_counter() - t0
mdp.nodes.NormalNoiseNode._execute = lambda self, x: x  # eval mode: no noise
times = []
for _ in range(cfg["repeats"]):
    t0 = time.perf_counter()
    y = flow.execute(test)
    times.append(time.perf_counter() - t0)
np.save(folder + "/out.npy", y)
deltas, level = [], 0  # --levels: each level's held-out outputs, each SFANode's deltas
if cfg["levels_out"]:
    y = test
    for node in nodes:
        y = node.execute(y)
        inner = node.node._flow if isinstance(node, mdp.hinet.CloneLayer) else [node]
        deltas += [n.d.tolist() for n in inner if isinstance(n, mdp.nodes.SFANode)]
        if isinstance(node, mdp.hinet.CloneLayer):
            np.save(folder + f"/level{level}.npy", y)
            level += 1
stats = {"fit": fit, "forward": sorted(times)[len(times) // 2], "single": single}
print(json.dumps({**stats, "deltas": deltas}))
"""


def level_outputs(model: torch.nn.Sequential, x: torch.Tensor) -> list[torch.Tensor]:
    """The outputs (N, dims) on the CPU after every `JoinFields` (one per level), then the
    network's own output: one forward, each part run on the part before it."""
    cuts = [i + 1 for i, layer in enumerate(model) if isinstance(layer, JoinFields)]
    outs = []
    with torch.inference_mode():
        for a, b in itertools.pairwise([0, *cuts, len(model)]):
            x = model[a:b](x)
            outs.append(x.cpu())
    return outs


def same_columns(a: np.ndarray, b: torch.Tensor) -> np.ndarray:
    """|corr| of each column of a with the same column of b (constant columns: 0)."""
    a64, b64 = torch.from_numpy(a).double(), b.double()
    a64, b64 = a64 - a64.mean(0), b64 - b64.mean(0)
    den = (a64.norm(dim=0) * b64.norm(dim=0)).clamp_min(1e-300)
    return ((a64 * b64).sum(0) / den).abs().numpy()


def delta_gaps(ours: Sequence[torch.Tensor], theirs: Sequence[torch.Tensor]) -> list[float]:
    """Largest |difference| of the delta values, layer by layer (over the outputs both have)."""
    gaps = []
    for a, b in zip(ours, theirs, strict=True):
        k = min(len(a), len(b))
        gaps.append(float((a[:k].double() - b[:k].double()).abs().max()))
    return gaps


def level_rows(
    plan: Sequence[HsfaLevel],
    ours: list[torch.Tensor],
    deltas: list[torch.Tensor],
    mdp_levels: list[np.ndarray],
    mdp_deltas: list[list[float]],
) -> list[list[str]]:
    """Rows (level, outputs, median and share > 0.99 of the same-column |corr|, largest
    delta difference per SFA layer) of our float64 network against MDP's, level by level."""
    theirs = [torch.tensor(d) for d in mdp_deltas]
    rows = []
    for i, (lv, y) in enumerate(zip(plan, ours, strict=True)):
        c = same_columns(mdp_levels[i], y)
        gaps = delta_gaps(deltas[2 * i : 2 * i + 2], theirs[2 * i : 2 * i + 2])  # reduce, out
        grids = f"{'x'.join(map(str, lv.in_grid))} -> {'x'.join(map(str, lv.out_grid))}"
        cells = [f"{np.median(c):.4f}", f"{(c > 0.99).mean():.1%}", _gaps(gaps)]
        rows.append([f"{i + 1}: {grids}", str(y.shape[-1]), *cells])
    top = delta_gaps(deltas[2 * len(plan) :], theirs[2 * len(plan) :])
    rows.append(["top", "", "", "", _gaps(top)])
    return rows


def _gaps(gaps: list[float]) -> str:
    return ", ".join(f"{g:.1e}" for g in gaps)


def best_corr(y: torch.Tensor, force: torch.Tensor) -> list[float]:
    """Best |corr| of the SLOWEST first outputs of y (N, K) with each of FORCES (N, 5)."""
    _, corr = ts.best_correlations(y[:, :SLOWEST].double(), force.double())
    names = ("ball_x", "ball_y", "dir_x", "dir_y", "paddle_y")
    return [abs(float(corr[names.index(f)])) for f in FORCES]


def measured(
    model: torch.nn.Module,
    x: torch.Tensor,
    starts: torch.Tensor,
    xt: torch.Tensor,
    force: torch.Tensor,
    repeats: int,
) -> list[float]:
    """[fit seconds, forward frames/s on xt, best |corr| with each of FORCES] of ``model``
    fitted on ``x``."""
    t_fit = timed(xt.device, lambda: ts.fit(model, x, episode_starts=starts))
    fps = forward_fps(model, xt, repeats)
    with torch.inference_mode():
        return [t_fit, fps, *best_corr(model(xt).cpu(), force)]


def figure_cells(figures: Sequence[float]) -> list[str]:
    """`measured`'s figures (or MDP's, in the same order) as table cells."""
    return [f"{figures[0]:.2f}", f"{figures[1]:,.0f}", *[f"{c:.3f}" for c in figures[2:]]]


def ratios(ours: Sequence[float], mdp: Sequence[float]) -> list[float]:
    """MDP/ours for the fit seconds, ours/MDP for the rest (so > 1 is ours better)."""
    rest = [o / m for o, m in zip(ours[1:], mdp[1:], strict=True)]
    return [mdp[0] / ours[0], *rest]


def compare(
    args: argparse.Namespace, device: torch.device
) -> tuple[list[list[str]], str, list[list[str]]]:
    """Table rows (quantity, ours, MDP, ratio) of the MDP comparison, the plan said, and
    with ``--levels`` the rows of `level_rows` and of our float64 network's correlations."""
    size = args.compare_size
    walk = {"seed": args.seed, "aim_prob": args.aim_prob}
    train = pong(size, args.envs, args.envs * args.steps, "collect", **walk)
    test = pong(size, args.envs, args.envs * args.test_steps, "analysis", **walk)
    plan = hsfa_plan((size, size), **SETTINGS)
    if DEFAULTS["degree"] != 2:
        raise SystemExit("MDP's QuadraticExpansionNode is degree 2 only")
    for lv in plan:
        (h, w, _), (fh, fw), s = lv.in_grid, lv.field, lv.stride
        if (h - fh) % s or (w - fw) % s:
            raise SystemExit(f"--compare-size {size}: the fields of {lv} do not tile its grid")
    x, xt = train.inputs.to(device), test.inputs.reshape(-1, test.inputs.shape[-1])
    force = test.driving_force.reshape(-1, test.driving_force.shape[-1])
    model = stack(size, device, args.weights)
    starts = train.starts.to(device)
    networks = [measured(model, x, starts, xt.to(device), force, args.repeats)]
    if args.top_lags:  # the same network, its last SFA breaking ties by lagged covariances
        lags = {"top_lags": args.top_lags, "top_lag_outputs": args.top_lag_outputs}
        tied = stack(size, device, args.weights, **lags)
        networks.append(measured(tied, x, starts, xt.to(device), force, args.repeats))
        del tied
    said = " -> ".join(f"{lv.in_grid[0]}" for lv in plan) + f" -> {plan[-1].out_grid[0]}"
    cells = [list(row) for row in zip(*map(figure_cells, networks), strict=True)]
    levels: list[list[str]] = []
    if args.levels and args.mdp_python:
        exact = stack(size, device, "pooled", matmul_dtype="float64")
        ts.fit(exact, x, episode_starts=starts).eval()
        *exact_levels, exact_out = level_outputs(exact, xt.to(device))
        exact_corr = best_corr(exact_out, force)
        exact_deltas = [layer.delta.cpu() for layer in exact if isinstance(layer, ts.SFA)]
        del exact
    if args.mdp_python:
        cfg = {
            "levels": [asdict(lv) for lv in plan],
            "input_std": DEFAULTS["input_noise_std"] * float(x.var((0, 1)).mean().sqrt()),
            "std": DEFAULTS["noise_std"],
            "out": DEFAULTS["out_features"],
            "top_layers": DEFAULTS["top_layers"],
            "cutoff": DEFAULTS["cutoff"],
            "repeats": args.mdp_repeats,
            "levels_out": bool(args.levels),
        }
        del x, model  # memory for MDP
        inputs = {"train": train.inputs.numpy(), "starts": train.starts.numpy(), "test": xt.numpy()}
        names = ["out"] + [f"level{i}" for i in range(len(plan))] * bool(args.levels)
        out, arrays = run_mdp(args.mdp_python, MDP_SCRIPT, inputs, [json.dumps(cfg)], names)
        res = json.loads(out.strip().splitlines()[-1])
        mdp_fps = len(xt) / res["forward"]
        mdp_corr = best_corr(torch.from_numpy(arrays["out"]), force)
        said += f" (MDP's fit without the {res['single']} one-frame episode segments)"
        mdp = [res["fit"], mdp_fps, *mdp_corr]
        for row, m in zip(cells, figure_cells(mdp), strict=True):
            row.append(m)
        for ours in networks:  # ratio columns in the order of our columns
            for row, r in zip(cells, ratios(ours, mdp), strict=True):
                row.append(f"{r:.2f}")
        if args.levels:
            mdp_levels = [arrays[f"level{i}"] for i in range(len(plan))]
            levels = level_rows(plan, exact_levels, exact_deltas, mdp_levels, res["deltas"])
            corr = " / ".join(f"{c:.4f}" for c in exact_corr)
            levels.append(["best abs corr (8 slowest), ours float64", "", corr, "", ""])
            corr = " / ".join(f"{c:.4f}" for c in mdp_corr)
            levels.append(["best abs corr (8 slowest), MDP", "", corr, "", ""])
    names = ["fit s", "forward frames/s", *[f"best abs corr {f} (8 slowest)" for f in FORCES]]
    return [[n, *c] for n, c in zip(names, cells, strict=True)], said, levels


def table(head: Sequence[str], rows: list[list[str]]) -> str:
    """A markdown table."""
    lines = [head, ["---"] * len(head), *rows]
    return "\n".join("| " + " | ".join(r) + " |" for r in lines)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--threads", type=int, default=None, help="also time with N torch threads")
    p.add_argument("--sizes", default="100,200", help="image sides of the speed table ('' none)")
    p.add_argument("--fit-frames", type=int, default=1000, help="frames the speed stacks fit")
    p.add_argument("--batch", type=int, default=1000, help="flat frames per forward batch")
    p.add_argument("--repeats", type=int, default=5, help="forward timings (median)")
    p.add_argument("--compare-size", type=int, default=100, help="0: no comparison")
    p.add_argument("--envs", type=int, default=20)
    p.add_argument("--steps", type=int, default=500, help="training frames per env")
    p.add_argument("--test-steps", type=int, default=200, help="held-out frames per env")
    p.add_argument(
        "--aim-prob", type=float, default=None, help="the walk's task.walk.aim_prob (comparison)"
    )
    p.add_argument("--seed", type=int, default=0, help="the comparison's walk seed (train.py's)")
    p.add_argument("--mdp-python", default=None, help="an interpreter with MDP 3.6")
    p.add_argument(
        "--weights",
        default="pooled",
        choices=ts.hsfa.FIELD_WEIGHTS,
        help="our field SFAs (hsfa_stack's weights; MDP's network is always pooled)",
    )
    p.add_argument(
        "--top-lags",
        default="10,20,40",
        help="also fit our network with these top_lags (hsfa_stack's; '' none)",
    )
    p.add_argument("--top-lag-outputs", type=int, default=8, help="hsfa_stack's top_lag_outputs")
    p.add_argument("--mdp-repeats", type=int, default=3, help="MDP forward timings (median)")
    p.add_argument(
        "--levels",
        action="store_true",
        help="with --mdp-python: also fit our network with float64 sums, compare it level by level",
    )
    args = p.parse_args(argv)
    if args.levels and not (args.mdp_python and args.compare_size):
        p.error("--levels compares with MDP: it needs --mdp-python and a --compare-size")
    args.sizes = [int(s) for s in args.sizes.split(",") if s]
    args.top_lags = [int(s) for s in args.top_lags.split(",") if s]
    device = torch.device(args.device)
    load = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    print(
        f"load={load} OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', 'default')} "
        f"device={device} threads={torch.get_num_threads()} "
        f"settings={SETTINGS} weights={args.weights} defaults={DEFAULTS} "
        f"plan features={LEVEL_FEATURES}"
    )
    if args.sizes:
        rows = speed_rows(args, device)
        print(
            f"\nforward of hsfa_stack fitted on {args.fit_frames} frames, median of {args.repeats}:"
        )
        print(table(["frames", "threads", "batch (frames x pixels)", "frames/s"], rows))
    if args.compare_size:
        if args.mdp_python:
            print(f"\nswitchboards: {switchboard_check(args.mdp_python)}")
        rows, said, levels = compare(args, device)
        tied = f"torch_sfa, top lags {args.top_lags} among {args.top_lag_outputs}"
        head = ["Pong", "torch_sfa", *[tied] * bool(args.top_lags)]
        if args.mdp_python:
            head += ["MDP 3.6", "ratio", *["ratio, top lags"] * bool(args.top_lags)]
        print(
            f"\n{args.compare_size}x{args.compare_size} Pong, grid {said}, {args.envs} x "
            f"{args.steps} training frames, {args.envs} x {args.test_steps} held out "
            f"(ratio: MDP/ours for seconds, ours/MDP otherwise):"
        )
        print(table(head, rows))
        if levels:
            print(
                "\nlevel by level, our network with float64 sums against "
                "MDP's on the held-out frames (same-column |corr| of each level's outputs; "
                "largest |difference| of the training delta values, per SFA layer: reduce, "
                "out; the top's layers):"
            )
            head = ["level", "outputs", "median \\|corr\\|", "share > 0.99", "delta gap"]
            print(table(head, levels))


if __name__ == "__main__":
    main()

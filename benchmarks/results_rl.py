"""RL results of the thesis (figures 4.9, 4.10, 4.15, 4.16): FEM on a linear policy over
different features, batched over independent searches.

For each method: collect random-walk data, fit the feature pipeline on it (SFA stack, PCA,
PCA+ICA, or nothing for the driving force), pick k outputs and standardize them on the same
data, then run ``--runs`` independent FEM searches for ``--episodes`` episodes each.  One
generation is one batched rollout of ``runs x popsize`` environments, each playing one
episode with its own parameter vector; FEM is then told the ``popsize`` returns of each
search in order (online updates, as in PyBrain).

Prints, per method, the mean reward over runs of the last episode, of the last 10% of the
episodes and of the last 500, plus fit and RL wall time and env steps/s; writes the
low-pass filtered mean reward curves (PNG) into ``--out``.

    python benchmarks/results_rl.py --task pong --image-size 10 --paddle-speed 15 \\
        --methods driving_force,pca,pca_ica,sfa --runs 100 --episodes 5000 --popsize 40

Methods: driving_force, driving_force_noise (Gaussian noise on the standardized driving
force during RL), sfa_driving_force (the SFA stack on the driving force), pca, pca_ica, sfa.

The rollout here is ``compact_rollout``: it steps the environment's pure functions on the
*active* episodes only (finished ones are dropped from the batch), so a generation costs
the sum of its episode lengths instead of ``R * P * max length``; it gives exactly the
returns of ``torch_sfa.rl.rollout`` for the same seed (``--check-rollout`` verifies that).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import torch
from torch import Tensor, nn

from torch_sfa import fit, pca_ica_stack, pca_stack, sfa_stack, slowness
from torch_sfa.envs import CartPole, Pong, collect
from torch_sfa.optim import FEM
from torch_sfa.rl import rollout

METHODS = ("driving_force", "driving_force_noise", "sfa_driving_force", "pca", "pca_ica", "sfa")
LABELS = {
    "driving_force": "RL on the driving force",
    "driving_force_noise": "driving force + noise",
    "sfa_driving_force": "SFA on the driving force",
    "pca": "PCA",
    "pca_ica": "PCA + ICA",
    "sfa": "SFA",
}


# --------------------------------------------------------------------------- features
class Features(nn.Module):
    """stack -> chosen columns -> standardization (-> optional noise during RL)."""

    def __init__(
        self,
        stack: nn.Module,
        index: Tensor,
        mean: Tensor,
        std: Tensor,
        noise_std: float = 0.0,
        seed: int = 0,
    ) -> None:
        super().__init__()
        self.stack = stack
        self.register_buffer("index", index.long())
        self.register_buffer("mean", mean)
        self.register_buffer("std", std)
        self.noise_std = float(noise_std)
        self.generator = torch.Generator().manual_seed(seed)

    @property
    def k(self) -> int:
        return int(self.index.numel())

    def forward(self, x: Tensor) -> Tensor:
        y = self.stack(x).index_select(-1, self.index)
        y = (y - self.mean) / self.std
        if self.noise_std > 0:
            y = y + self.noise_std * torch.randn(y.shape, generator=self.generator, dtype=y.dtype)
        return y


def make_env(args, num_envs: int, seed: int, time_frame: bool | None = None):
    tf = args.time_frame if time_frame is None else time_frame
    if args.task == "pong":
        return Pong(
            num_envs,
            image_size=args.image_size,
            paddle_speed=args.paddle_speed,
            time_frame=tf,
            seed=seed,
        )
    return CartPole(
        num_envs,
        width=args.width,
        height=args.height,
        time_frame=tf,
        seed=seed,
        max_steps=args.max_steps or 1000,
    )


def build_features(method: str, args, data) -> tuple[Features, dict]:
    """Fit the pipeline of ``method`` on the collected random-walk ``data``."""
    source = "driving_force" if "driving_force" in method else "frames"
    x = data.driving_force if source == "driving_force" else data.frames
    starts = data.episode_starts
    info: dict = {"source": source}
    if method in ("driving_force", "driving_force_noise"):
        stack: nn.Module = nn.Identity()
        index = torch.arange(x.shape[-1])
    else:
        if method in ("sfa", "sfa_driving_force"):
            kw = {} if args.sfa_noise is None else {"noise_std": args.sfa_noise}
            stack = sfa_stack(layers=args.layers, out_features=32, seed=args.seed, **kw)
        elif method == "pca":
            stack = pca_stack(32)
        elif method == "pca_ica":
            stack = pca_ica_stack(32, seed=args.seed)
        else:
            raise ValueError(method)
        fit(stack, x, episode_starts=starts)
        with torch.no_grad():
            y = stack(x)
        k = min(args.k, y.shape[-1])
        if method == "pca":  # PCA's own order: largest variance first
            index = torch.arange(k)
        else:  # the k slowest outputs on the training data
            _, eta = slowness(y, starts)
            eta = torch.nan_to_num(eta, nan=float("inf"))
            index = torch.argsort(eta)[:k]
            info["eta"] = [round(float(e), 3) for e in eta[index]]
    with torch.no_grad():
        y = stack(x).index_select(-1, index).reshape(-1, index.numel()).double()
    mean, std = y.mean(0), y.std(0, correction=0)
    std = torch.where(std > 1e-8, std, torch.ones_like(std))
    if not args.standardize:
        mean, std = torch.zeros_like(mean), torch.ones_like(std)
    noise = args.df_noise if method == "driving_force_noise" else 0.0
    feats = Features(stack, index, mean.float(), std.float(), noise, seed=args.seed + 7)
    return feats.eval(), info


# --------------------------------------------------------------------------- rollout
def _take(state, keep: Tensor):
    return type(state)(**{f.name: getattr(state, f.name)[keep] for f in dataclasses.fields(state)})


@torch.no_grad()
def compact_rollout(
    env, features, params: Tensor, max_steps: int, *, source: str, seed: int, bias: bool = True
) -> tuple[Tensor, Tensor, int]:
    """One episode per parameter vector (R, P, n); only active episodes are computed.

    Same initial states (``env.reset(seed)`` draws them with ``reset_state``), same
    dynamics and renders as ``torch_sfa.rl.rollout``: returns ``(returns (R, P),
    lengths (R, P), env steps)`` where env steps is the sum of the lengths.
    """
    R, P, n = params.shape
    N = R * P
    p = env.params
    gen = torch.Generator().manual_seed(int(seed))
    state = env._reset_state(p, N, gen, env.device, env.dtype)
    theta = params.reshape(N, n).float()
    idx = torch.arange(N)
    returns = torch.zeros(N, dtype=torch.float64)
    lengths = torch.zeros(N, dtype=torch.int64)
    frame = env._render(state, p) if source == "frames" else None
    prev = frame
    k = n - int(bias)
    total = 0
    for _ in range(int(max_steps)):
        b = idx.numel()
        if source == "frames":
            obs = torch.stack((frame, prev), 1) if env.time_frame else frame
            x = obs.reshape(b, -1)
        else:
            x = env._driving_force(state)
        f = features(x)
        th = theta[idx] if b < N else theta
        a = (th[:, :k] * f).sum(-1)
        if bias:
            a = a + th[:, k]
        state, reward, term, trunc = env._step_state(state, a, p)
        returns[idx] += reward.double()
        lengths[idx] += 1
        total += b
        keep = ~(term | trunc)
        if not bool(keep.any()):
            break
        if not bool(keep.all()):
            state = _take(state, keep)
            idx = idx[keep]
            if source == "frames":
                frame = frame[keep]
        if source == "frames":
            prev = frame
            frame = env._render(state, p)
    return returns.reshape(R, P), lengths.reshape(R, P), total


def check_rollout(args, feats: Features, source: str) -> None:
    """compact_rollout == torch_sfa.rl.rollout on random parameters."""
    R, P = 4, 8
    n = feats.k + int(args.bias)
    params = torch.randn(R, P, n, generator=torch.Generator().manual_seed(3))
    env = make_env(args, R * P, seed=0)
    ref = rollout(env, feats, params, 1000, source=source, seed=11)
    mine, lengths, _ = compact_rollout(
        env, feats, params, 1000, source=source, seed=11, bias=args.bias
    )
    same = torch.equal(ref.returns.double(), mine) and torch.equal(ref.lengths, lengths)
    diff = (ref.returns.double() - mine).abs().max().item()
    print(f"  check-rollout: identical={same} max|diff|={diff}")


# --------------------------------------------------------------------------- training
def train(method: str, args, feats: Features, source: str) -> dict:
    R, P = args.runs, args.popsize
    gens = args.episodes // P
    n = feats.k + int(args.bias)
    settings = {}
    for key in ("forget", "cov_forget", "window", "inflation", "top_fraction", "min_std"):
        v = getattr(args, key)
        if v is not None:
            settings[key] = v
    if args.diagonal:
        settings["diagonal"] = True
    opt = FEM(torch.zeros(R, n), std=args.std, seed=args.seed, **settings)
    env = make_env(args, 1, seed=0)  # only its params / pure functions are used
    max_steps = args.max_steps or env.params.max_steps
    curve = torch.empty(R, gens * P)
    steps = 0
    t0 = time.perf_counter()
    for g in range(gens):
        samples = opt.ask(P)
        ret, _, s = compact_rollout(
            env,
            feats,
            samples,
            max_steps,
            source=source,
            seed=args.seed * 1_000_003 + g,
            bias=args.bias,
        )
        opt.tell(samples, ret.to(samples.dtype))
        curve[:, g * P : (g + 1) * P] = ret.float()
        steps += s
        if args.verbose and (g % max(1, gens // 10) == 0 or g == gens - 1):
            st = opt.stats()
            print(
                f"    {method} gen {g + 1}/{gens} mean {ret.mean():.2f} "
                f"step_size {st['step_size']:.3g} {time.perf_counter() - t0:.0f}s",
                flush=True,
            )
    seconds = time.perf_counter() - t0
    return {
        "curve": curve,
        "seconds": seconds,
        "steps": steps,
        "stats": opt.stats(),
        "center": opt.center.clone(),
    }


@torch.no_grad()
def ceiling(args, feats: Features, data, source: str, episodes: int = 1000) -> dict:
    """Least-squares imitation of a near-optimal controller: an upper-bound probe.

    Pong: regress the deadbeat tracker ``(ball_y - paddle_y) / paddle_speed`` (unclamped; on
    the driving force it is linear and scores 10/10 on Pong easy) on the policy's features
    over the random-walk data, then play ``episodes`` episodes with that fixed linear
    policy. Tells whether a linear policy on these k features *can* play near-optimally,
    independent of the search.
    """
    if args.task != "pong":
        return {}
    x = data.driving_force if source == "driving_force" else data.frames
    f = feats(x.reshape(-1, x.shape[-1])).double()
    df = data.driving_force.reshape(-1, data.driving_force.shape[-1]).double()
    target = (df[:, 1] - df[:, 4]) / args.paddle_speed  # the policy clamps; don't
    a = torch.cat([f, torch.ones(f.shape[0], 1, dtype=f.dtype)], 1) if args.bias else f
    w = torch.linalg.lstsq(a, target[:, None]).solution[:, 0]
    r2 = 1 - ((a @ w - target) ** 2).mean() / target.var(correction=0)
    env = make_env(args, 1, seed=0)
    params = w.float().expand(1, episodes, -1).contiguous()
    ret, _, _ = compact_rollout(
        env, feats, params, env.params.max_steps, source=source, seed=12345, bias=args.bias
    )
    return {
        "ceiling_reward": float(ret.mean()),
        "ceiling_r2": float(r2),
        "ceiling_norm": float(w.norm()),
    }


def summary(curve: Tensor) -> dict[str, float]:
    e = curve.shape[1]
    tenth = max(1, e // 10)
    return {
        "last_episode": float(curve[:, -1].mean()),
        "last_10pct": float(curve[:, -tenth:].mean()),
        "last_500": float(curve[:, -min(500, e) :].mean()),
        "runs_last500_ge_9.5": int((curve[:, -min(500, e) :].mean(1) >= 9.5).sum()),
    }


def low_pass(y: Tensor, width: int) -> Tensor:
    """Moving average (valid part, edges shrink the window) - the thesis' 'low pass filter'."""
    if width <= 1:
        return y
    c = torch.cat([torch.zeros(1, dtype=torch.float64), y.double().cumsum(0)])
    i = torch.arange(y.numel())
    lo = (i - width // 2).clamp(min=0)
    hi = (i + width - width // 2).clamp(max=y.numel())
    return ((c[hi] - c[lo]) / (hi - lo)).float()


def plot(results: dict, args, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for method, res in results.items():
        mean = res["curve"].mean(0)
        width = args.filter or max(1, mean.numel() // 50)
        ax.plot(
            torch.arange(1, mean.numel() + 1),
            low_pass(mean, width),
            label=f"{LABELS[method]} ({res['summary']['last_500']:.2f})",
        )
    ax.set_xlabel("episode")
    ax.set_ylabel(f"mean reward ({args.runs} runs, low-pass filtered)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--task", choices=("pong", "cartpole"), default="pong")
    ap.add_argument("--image-size", type=int, default=10)
    ap.add_argument("--paddle-speed", type=float, default=15.0)
    ap.add_argument("--width", type=int, default=50, help="cart-pole image width")
    ap.add_argument("--height", type=int, default=10, help="cart-pole image height")
    ap.add_argument("--time-frame", action="store_true")
    ap.add_argument("--methods", default="driving_force,pca,pca_ica,sfa")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--popsize", type=int, default=10)
    ap.add_argument("--k", type=int, default=8, help="features given to the policy")
    ap.add_argument("--layers", type=int, default=5, help="SFA stack layers")
    ap.add_argument("--frames", type=int, default=20000, help="random-walk frames to fit on")
    ap.add_argument("--fit-envs", type=int, default=10)
    ap.add_argument("--sfa-noise", type=float, default=None, help="stack noise (default: stack's)")
    ap.add_argument("--df-noise", type=float, default=0.1, help="driving_force_noise std")
    ap.add_argument("--no-standardize", dest="standardize", action="store_false")
    ap.add_argument("--no-bias", dest="bias", action="store_false")
    ap.add_argument("--std", type=float, default=1.0, help="FEM initial std")
    ap.add_argument("--forget", type=float, default=None)
    ap.add_argument("--cov-forget", type=float, default=None)
    ap.add_argument("--window", type=int, default=None)
    ap.add_argument("--inflation", type=float, default=None)
    ap.add_argument("--top-fraction", type=float, default=None)
    ap.add_argument("--min-std", type=float, default=None)
    ap.add_argument("--diagonal", action="store_true")
    ap.add_argument("--max-steps", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--filter", type=int, default=None, help="moving-average width (episodes)")
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--name", default=None, help="file stem of the figure / json")
    ap.add_argument("--check-rollout", action="store_true")
    ap.add_argument(
        "--ceiling",
        action="store_true",
        help="also evaluate the least-squares imitation of the tracker (Pong); "
        "with --episodes 0 only that",
    )
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    methods = [m for m in args.methods.split(",") if m]
    for m in methods:
        if m not in METHODS:
            ap.error(f"unknown method {m!r}; choose from {', '.join(METHODS)}")
    if args.episodes % args.popsize or args.episodes < 0:
        ap.error("--episodes must be a multiple of --popsize")

    t_all = time.perf_counter()
    if args.task == "pong":
        task = f"Pong {args.image_size}x{args.image_size} paddle_speed {args.paddle_speed:g}"
    else:
        task = f"cart-pole {args.width}x{args.height}"
    if args.time_frame:
        task += " + time frame"
    print(
        f"{task}: runs {args.runs} x episodes {args.episodes}, popsize {args.popsize} "
        f"(R x P = {args.runs * args.popsize} envs/generation), k {args.k}, "
        f"FEM std {args.std}, bias {args.bias}, seed {args.seed}",
        flush=True,
    )
    t0 = time.perf_counter()
    steps = args.frames // args.fit_envs
    data = collect(make_env(args, args.fit_envs, seed=args.seed + 1), steps, seed=args.seed + 1)
    print(
        f"random walk: {args.fit_envs} x {steps} frames in {time.perf_counter() - t0:.1f}s",
        flush=True,
    )
    results = {}
    for method in methods:
        t0 = time.perf_counter()
        feats, info = build_features(method, args, data)
        fit_s = time.perf_counter() - t0
        if args.check_rollout:
            check_rollout(args, feats, info["source"])
        if args.ceiling:
            c = ceiling(args, feats, data, info["source"])
            print(
                f"  {method} k={feats.k}: linear imitation of the tracker: R^2 "
                f"{c['ceiling_r2']:.3f}, reward {c['ceiling_reward']:.3f} (|w| "
                f"{c['ceiling_norm']:.2f})",
                flush=True,
            )
            if args.episodes == 0:
                continue
        res = train(method, args, feats, info["source"])
        res["fit_seconds"] = fit_s
        res["summary"] = summary(res["curve"])
        results[method] = res
        s = res["summary"]
        eta = f" eta {info['eta']}" if "eta" in info and args.verbose else ""
        print(
            f"{method:20s} k={feats.k:2d} last episode {s['last_episode']:.3f}  "
            f"last 10% {s['last_10pct']:.3f}  last 500 {s['last_500']:.3f}  "
            f"runs>=9.5 {s['runs_last500_ge_9.5']}/{args.runs}  fit {fit_s:.1f}s  "
            f"RL {res['seconds']:.1f}s  {res['steps'] / res['seconds']:.0f} env steps/s "
            f"(final step size {res['stats']['step_size']:.3g}){eta}",
            flush=True,
        )
    total = time.perf_counter() - t_all
    print(f"total wall time {total:.1f}s")
    if not results:
        return
    out = Path(args.out)
    stem = args.name or (
        f"rl_{args.task}_"
        + (
            f"{args.image_size}_speed{args.paddle_speed:g}"
            if args.task == "pong"
            else f"{args.width}x{args.height}"
        )
        + ("_tf" if args.time_frame else "")
        + "_"
        + "-".join(methods)
    )
    plot(
        results,
        args,
        out / f"{stem}.png",
        f"{task}, {args.runs} runs x {args.episodes} episodes, popsize {args.popsize}, k {args.k}",
    )
    summ = {
        m: {
            **r["summary"],
            "fit_seconds": r["fit_seconds"],
            "rl_seconds": r["seconds"],
            "env_steps": r["steps"],
        }
        for m, r in results.items()
    }
    (out / f"{stem}.json").write_text(
        json.dumps({"args": vars(args), "results": summ, "total_seconds": total}, indent=1)
    )
    print(f"wrote {out / (stem + '.png')}")


if __name__ == "__main__":
    main()

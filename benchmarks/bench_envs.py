"""Throughput of the batched environments against a per-frame Pillow renderer.

Prints, measured in one run: frames/s of batched ``step + render`` (Pong 10x10 and
50x50, cart-pole 50x10, B = 4096), the same with ``reuse_buffers=True`` (frames
rendered into preallocated buffers: no page faults), a per-frame Pillow renderer
of the same scenes (the thesis method: draw at 4x the size, downsample with a box
filter), the ratio, and the fraction of the memory write bandwidth (a large
tensor fill, measured here) that the float32 frames use.

    python benchmarks/bench_envs.py [--device cpu|cuda] [--batch 4096] [--threads 1]
        [--pong-sizes 10 50]  (e.g. --pong-sizes 100 200 --batch 256 for large frames)
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable
from functools import partial

import numpy as np
import torch
from PIL import Image, ImageDraw

from torch_sfa.envs import CartPole, Pong, VectorEnv


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def median_time(
    fn: Callable[[], object], reps: int, device: torch.device, warmup: int = 3
) -> float:
    for _ in range(warmup):
        fn()
    sync(device)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        sync(device)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def pillow_pong(df: np.ndarray, env: VectorEnv) -> np.ndarray:
    """One Pong frame the thesis way: PIL drawing at 4x, box-filter downsampling."""
    p = env.params
    n = p.image_size
    s = 4 * n / p.field_size
    img = Image.new("L", (4 * n, 4 * n), 0)
    d = ImageDraw.Draw(img)
    w = p.wall_width * s
    big = 4 * n
    d.rectangle([0, 0, big, w], fill=255)
    d.rectangle([0, big - w, big, big], fill=255)
    d.rectangle([big - w, 0, big, big], fill=255)
    bx, by, _, _, py = df
    half = p.paddle_length / 2
    d.rectangle([0, (py - half) * s, p.paddle_width * s, (py + half) * s], fill=255)
    r = p.ball_radius * s
    d.ellipse([bx * s - r, by * s - r, bx * s + r, by * s + r], fill=255)
    return np.asarray(img.resize((n, n), Image.BOX), dtype=np.float32) / 255.0


def pillow_cartpole(df: np.ndarray, env: VectorEnv) -> np.ndarray:
    """One cart-pole frame the thesis way."""
    p = env.params
    w, h = 4 * p.width, 4 * p.height
    s = w / (2 * p.view_half_width)
    img = Image.new("L", (w, h), 0)
    d = ImageDraw.Draw(img)
    theta, _, x, _ = df
    cx = (x + p.view_half_width) * s
    top = h - p.cart_height * s
    d.rectangle([cx - p.cart_width * s / 2, top, cx + p.cart_width * s / 2, h], fill=255)
    length, hw = 2 * p.pole_half_length * s, p.pole_width * s / 2
    ux, uy = math.sin(theta), -math.cos(theta)
    nx, ny = -uy, ux
    corners = [
        (cx + nx * hw, top + ny * hw),
        (cx + nx * hw + ux * length, top + ny * hw + uy * length),
        (cx - nx * hw + ux * length, top - ny * hw + uy * length),
        (cx - nx * hw, top - ny * hw),
    ]
    d.polygon(corners, fill=255)
    return np.asarray(img.resize((p.width, p.height), Image.BOX), dtype=np.float32) / 255.0


def fill_bandwidth(device: torch.device, reps: int) -> float:
    """Bytes/s of ``fill_`` on a 256 MiB float32 tensor."""
    x = torch.empty(64 * 1024 * 1024, device=device, dtype=torch.float32)
    t = median_time(lambda: x.fill_(1.0), reps, device)
    return x.numel() * 4 / t


def bench(name: str, make, pil, args, bandwidth: float) -> None:
    env = make(reuse_buffers=False)
    dev = env.device
    b = env.num_envs
    env.reset(seed=0)
    gen = torch.Generator(device=dev).manual_seed(1)
    actions = [torch.rand(b, generator=gen, device=dev) * 2 - 1 for _ in range(8)]
    it = iter(range(10**9))

    def step() -> None:
        env.step(actions[next(it) % 8])

    fps = b / median_time(step, args.reps, dev)
    reuse = make(reuse_buffers=True)
    reuse.reset(seed=0)
    fps_reuse = b / median_time(lambda: reuse.step(actions[next(it) % 8]), args.reps, dev)
    # Pillow on the same scenes (driving forces from the batched run)
    df = env.driving_force[: args.pillow_frames].cpu().double().numpy()
    t0 = time.perf_counter()
    for row in df:
        pil(row, env)
    pil_fps = len(df) / (time.perf_counter() - t0)
    h, w = env.frame_shape
    frac = fps * h * w * 4 / bandwidth
    print(
        f"{name:<16} {fps:>12,.0f} {fps_reuse:>14,.0f} {pil_fps:>10,.0f} "
        f"{fps / pil_fps:>8.1f}x {frac:>9.1%} {fps_reuse * h * w * 4 / bandwidth:>9.1%}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--reps", type=int, default=21)
    ap.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads (default 1: on a shared machine OpenMP spin-waits make "
        "2 threads 10-100x slower for these small ops; 0 keeps torch's default)",
    )
    ap.add_argument("--pillow-frames", type=int, default=2000)
    ap.add_argument(
        "--pong-sizes", type=int, nargs="+", default=[10, 50], help="Pong image sizes to run"
    )
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    dev = torch.device(args.device)
    bw = fill_bandwidth(dev, 11)
    threads = torch.get_num_threads()
    print(f"device {dev}, torch {torch.__version__}, threads {threads}, B={args.batch}")
    print(f"memory write bandwidth (fill_ of 256 MiB float32): {bw / 1e9:.1f} GB/s")
    print(
        f"{'env':<16} {'frames/s':>12} {'reused buf/s':>14} {'Pillow/s':>10} {'ratio':>9} "
        f"{'of bw':>9} {'reused bw':>9}"
    )
    b = args.batch
    for n in args.pong_sizes:
        bench(f"Pong {n}x{n}", partial(Pong, b, n, device=dev), pillow_pong, args, bw)
    bench("CartPole 50x10", partial(CartPole, b, 50, 10, device=dev), pillow_cartpole, args, bw)


if __name__ == "__main__":
    main()

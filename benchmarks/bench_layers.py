"""Fit time of the thesis SFA stack vs. this machine's roofline, and forward throughput.

    python benchmarks/bench_layers.py [--device cpu|cuda] [--frames 20000] [--size 50]
        [--parts] [--fit-only] [--repeats N]

``--mdp-python PATH`` also fits the same frames with MDP 3.6's equivalent flow
(NoiseNode -> SFANode(32) -> 4 x [NoiseNode -> QuadraticExpansionNode -> SFANode(32)],
noise std fixed to what torch_sfa's relative Noise draws) in that interpreter (MDP 3.6 needs
numpy < 1.24, hence its own venv) and prints the two fit times side by side.

``--parts`` adds the per-part breakdown of a second, hand-driven fit: per fittable layer
the accumulation (X^T X and dX^T dX products, casts and copies), the solve
(eigh/Cholesky) and the propagation (forward of the layer and those before it), plus the
layer-1 pieces on their own (one chunk product in float64/float32, eigh and Cholesky of a
D x D covariance).

The data is a Gaussian blob doing a random walk on a size x size image (float32,
rendered in torch, in chunks). The roofline is the unavoidable work of the stack's first
SFA layer, measured in the same process (issue 12's definition): the two covariance
products X^T X and dX^T dX of every chunk (full matrix products in the SFA's matmul
dtype), one Cholesky factorisation of the D x D covariance and one solve for the kept
eigenpairs (the faster of a full eigh and `linalg.pencil_slowest`, the subset solver the
fit uses). ``--matmul-dtype`` defaults to the stack's own (`sfa_stack`: float32).

OMP_WAIT_POLICY defaults to PASSIVE here: on a shared 2-core machine spinning OpenMP
threads make LAPACK's eigh up to 10x slower and the timings meaningless.
THP_MEM_ALLOC_ENABLE defaults to 1, as in train.py (huge pages for large tensors).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch starts OpenMP
os.environ.setdefault("THP_MEM_ALLOC_ENABLE", "1")  # huge pages, as train.py (see there)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))  # its helper _mdp

import torch  # noqa: E402
from _mdp import run_mdp  # noqa: E402

from torch_sfa import fit, is_fittable, sfa_stack  # noqa: E402
from torch_sfa.layers import linalg  # noqa: E402


def blob_frames(frames: int, size: int, *, seed: int, device: torch.device) -> torch.Tensor:
    """(frames, size*size) float32 frames of a blob whose centre does a reflected random walk."""
    g = torch.Generator().manual_seed(seed)
    steps = torch.randn(frames, 2, generator=g, dtype=torch.float64) * (size / 50)
    pos = (steps.cumsum(0) + size / 2) % (2 * size)
    pos = torch.where(pos > size, 2 * size - pos, pos).to(device=device, dtype=torch.float32)
    grid = torch.arange(size, device=device, dtype=torch.float32) + 0.5
    sigma = max(size / 12, 0.8)
    gx = torch.exp(-((grid - pos[:, :1]) ** 2) / (2 * sigma**2))
    gy = torch.exp(-((grid - pos[:, 1:]) ** 2) / (2 * sigma**2))
    img = gy[:, :, None] * gx[:, None, :]
    img = torch.where(img < 1e-3, torch.zeros_like(img), img)  # exactly constant border
    return img.reshape(frames, size * size)


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def stack(seed: int, matmul_dtype: str | None) -> torch.nn.Sequential:
    """The thesis stack, its SFA products in ``matmul_dtype`` (None: `sfa_stack`'s default)."""
    if matmul_dtype is None:
        return sfa_stack(seed=seed)
    return sfa_stack(seed=seed, matmul_dtype=matmul_dtype)


def roofline(chunks: list[torch.Tensor], dtype: torch.dtype, k: int = 32) -> float:
    """Seconds of the first layer's unavoidable work: its two products per chunk, one
    Cholesky of the covariance and one solve for its k slowest eigenpairs."""
    device = chunks[0].device
    d = chunks[0].shape[1]
    shift = chunks[0].double().mean(0).to(dtype)
    acc = torch.zeros(d, d, dtype=torch.float64, device=device)
    dacc = torch.zeros(d, d, dtype=torch.float64, device=device)
    sync(device)
    t0 = time.perf_counter()
    for c in chunks:
        x = c.to(dtype) - shift
        dx = x[1:] - x[:-1]
        acc += x.T @ x
        dacc += dx.T @ dx
    sync(device)
    t_mm = time.perf_counter() - t0
    eye = torch.eye(d, dtype=torch.float64, device=device)
    cov = acc / acc.diagonal().mean() + 1e-3 * eye  # the blob's constant pixels: SFA's Noise
    dcov = dacc / acc.diagonal().mean() + 1e-3 * eye
    t_chol = timed(device, lambda: torch.linalg.cholesky(cov))
    t_eigh = timed(device, lambda: torch.linalg.eigh(cov))
    t_sub = timed(device, lambda: linalg.pencil_slowest(dcov, cov, k, floor=1e-3 * 0.99))
    return t_mm + t_chol + min(t_eigh, t_sub)


def timed(device: torch.device, f) -> float:
    """Seconds of one call of f()."""
    sync(device)
    t0 = time.perf_counter()
    f()
    sync(device)
    return time.perf_counter() - t0


def parts(chunks: list[torch.Tensor], model: torch.nn.Sequential) -> list[tuple[str, float]]:
    """(part, seconds) of a fit driven by hand like torch_sfa.fit's in-memory path."""
    device = chunks[0].device
    out: list[tuple[str, float]] = []
    model.train()
    data = list(chunks)
    with torch.no_grad():
        for i, m in enumerate(model):
            if is_fittable(m):
                m.reset()
                out.append(
                    (
                        f"{i} {type(m).__name__} accumulate",
                        timed(device, lambda m=m: [m.partial_fit(c) for c in data]),
                    )
                )
                out.append((f"{i} {type(m).__name__} solve", timed(device, m.finalize)))
            if i < len(model) - 1:

                def step(m=m):
                    data[:] = [m(c) for c in data]

                out.append((f"{i} {type(m).__name__} forward", timed(device, step)))
    d = chunks[0].shape[1]
    c32 = chunks[0]
    c64 = c32.double()
    cov = c64.T @ c64 / c64.shape[0] + torch.eye(d, dtype=torch.float64, device=device)
    out.append(
        (f"piece: X^T X float64 chunk {tuple(c32.shape)}", timed(device, lambda: c64.T @ c64))
    )
    out.append(
        (f"piece: X^T X float32 chunk {tuple(c32.shape)}", timed(device, lambda: c32.T @ c32))
    )
    out.append(("piece: cast chunk to float64", timed(device, lambda: c32.double())))
    out.append((f"piece: eigh {d} x {d}", timed(device, lambda: torch.linalg.eigh(cov))))
    out.append((f"piece: cholesky {d} x {d}", timed(device, lambda: torch.linalg.cholesky(cov))))
    return out


MDP_SCRIPT = """
import sys, time
import numpy as np
import mdp
x = np.load(sys.argv[1] + "/frames.npy").astype("float64")
chunk, in_std, std = int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
def noise(s):
    return mdp.nodes.NoiseNode(noise_args=(0, s))
nodes = [noise(in_std), mdp.nodes.SFANode(output_dim=32)]
for _ in range(4):
    nodes += [noise(std), mdp.nodes.QuadraticExpansionNode(), mdp.nodes.SFANode(output_dim=32)]
flow = mdp.Flow(nodes)
chunks = [x[i : i + chunk] for i in range(0, len(x), chunk)]
t0 = time.perf_counter()
flow.train([chunks] * len(nodes))
print(time.perf_counter() - t0)
"""


def mdp_fit_seconds(python: str, frames: torch.Tensor, chunk: int) -> float:
    """Seconds of MDP 3.6's flow fit on the same frames, run in the interpreter `python`."""
    import numpy as np

    x = frames.cpu().numpy()
    in_std = 0.005 * float(np.sqrt(x.var(0).sum()))  # Noise(relative="total") on the frames
    out, _ = run_mdp(python, MDP_SCRIPT, {"frames": x}, [chunk, in_std, "0.01"])
    return float(out.strip().splitlines()[-1])


def forward_throughput(device: torch.device, reps: int) -> float:
    """Median frames/s of a 4096 x 100 batch through a stack fitted on 10x10 frames."""
    data = blob_frames(5000, 10, seed=1, device=device)
    model = fit(sfa_stack(seed=0).to(device), data)
    batch = blob_frames(4096, 10, seed=2, device=device)
    times = []
    with torch.inference_mode():
        for _ in range(3):
            model(batch)
        for _ in range(reps):
            sync(device)
            t0 = time.perf_counter()
            model(batch)
            sync(device)
            times.append(time.perf_counter() - t0)
    return batch.shape[0] / statistics.median(times)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--frames", type=int, default=20000)
    p.add_argument("--size", type=int, default=50)
    p.add_argument("--chunk", type=int, default=2000)
    p.add_argument("--matmul-dtype", default=None, choices=["float64", "float32"])
    p.add_argument("--reps", type=int, default=20)
    p.add_argument("--stream", action="store_true", help="also time fitting from a stream")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--parts", action="store_true", help="print the per-part breakdown")
    p.add_argument("--fit-only", action="store_true", help="only the fit (and --parts)")
    p.add_argument("--repeats", type=int, default=1, help="fits to time (median printed)")
    p.add_argument("--mdp-python", default=None, help="an interpreter with MDP 3.6")
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    mm_dtype = args.matmul_dtype
    products = stack(0, mm_dtype)[1].matmul_dtype  # what the SFA layers use

    frames = blob_frames(args.frames, args.size, seed=0, device=device)
    chunks = list(frames.split(args.chunk))
    d = frames.shape[1]
    load = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    print(
        f"load={load} OMP_WAIT_POLICY={os.environ['OMP_WAIT_POLICY']} device={device} "
        f"threads={torch.get_num_threads()} frames={args.frames} "
        f"features={d} chunk={args.chunk} matmul_dtype={str(products).split('.')[-1]}"
    )
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)

    rss_data = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if not args.fit_only:
        t_roof_before = roofline(chunks, products)
    fits = []
    for _ in range(args.repeats):
        model = stack(0, mm_dtype).to(device)
        fits.append(timed(device, lambda model=model: fit(model, chunks)))
    t_fit = statistics.median(fits)
    print(
        f"fit seconds:       {t_fit:.2f}  (median of {len(fits)}: "
        f"{', '.join(f'{t:.2f}' for t in fits)})"
    )
    if args.mdp_python:
        t_mdp = statistics.median(
            mdp_fit_seconds(args.mdp_python, frames, args.chunk) for _ in range(args.repeats)
        )
        print(f"MDP 3.6 fit seconds: {t_mdp:.2f}  (same frames and chunks, {args.mdp_python})")
        print(f"MDP / torch_sfa:   {t_mdp / t_fit:.2f}x  (target >= 4)")
    if not args.fit_only:
        t_roof = 0.5 * (t_roof_before + roofline(chunks, products))  # load drifts
        print(
            f"roofline seconds:  {t_roof:.2f}  (mean of a run before and after the fit; "
            f"layer 1: 2 products x {len(chunks)} chunks + cholesky {d} + 32 eigenpairs)"
        )
        print(f"fit / roofline:    {t_fit / t_roof:.2f}  (target <= 1.3)")
    if args.parts:
        rows = parts(chunks, stack(0, mm_dtype).to(device))
        total = sum(t for name, t in rows if not name.startswith("piece"))
        print(f"parts (hand-driven fit, total {total:.2f} s):")
        for name, t in rows:
            print(f"  {name:<48} {t:7.3f} s")
    if args.fit_only:
        return
    if args.stream:
        model = stack(0, mm_dtype).to(device)
        t0 = time.perf_counter()
        fit(model, lambda: iter(chunks))
        sync(device)
        print(f"fit seconds (stream, prefix re-run per layer): {time.perf_counter() - t0:.2f}")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"peak memory:       {rss:.0f} MiB RSS (after making the data: {rss_data:.0f} MiB; "
        f"data: {frames.numel() * 4 / 2**20:.0f} MiB)"
    )
    if device.type == "cuda":
        print(f"peak CUDA memory:  {torch.cuda.max_memory_allocated(device) / 2**20:.0f} MiB")
    threads = torch.get_num_threads()
    for n in sorted({1, threads}) if device.type == "cpu" else [threads]:
        torch.set_num_threads(n)
        fps = forward_throughput(device, args.reps)
        print(
            f"forward frames/s:  {fps:,.0f}  (threads={n}; 4096 x 100 batch, median of "
            f"{args.reps}; target >= 300,000)"
        )
    torch.set_num_threads(threads)


if __name__ == "__main__":
    main()

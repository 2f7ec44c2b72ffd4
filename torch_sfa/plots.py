"""PNG figures of a run: reward curve (figure 4.9 style), eta plot (figures 4.1-4.7) and
the slowness heat map of the input pixels (figure 4.8).

matplotlib is an optional dependency: it is imported lazily, with the Agg backend, and a
missing matplotlib skips the figures with a warning instead of failing the run.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from torch_sfa.analysis import moving_average


def _pyplot() -> Any | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        warnings.warn("matplotlib is not installed: skipping the PNG figures", stacklevel=3)
        return None
    return plt


def reward_curve(path: Path, returns: Tensor, title: str = "") -> Path | None:
    """returns (R, E): mean over runs per episode, its min-max band, and a smoothed mean."""
    plt = _pyplot()
    if plt is None or returns.numel() == 0:
        return None
    r = returns.float().cpu()
    x = torch.arange(1, r.shape[1] + 1).numpy()
    mean = r.mean(0)
    lo, hi = r.min(0).values.numpy(), r.max(0).values.numpy()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.fill_between(x, lo, hi, alpha=0.15, label="min-max over runs")
    ax.plot(x, mean.numpy(), lw=0.7, alpha=0.6, label=f"mean over {r.shape[0]} runs")
    smoothed = moving_average(mean, max(1, r.shape[1] // 50)).numpy()
    ax.plot(x, smoothed, lw=2, label="mean, smoothed")
    ax.set_xlabel("episode")
    ax.set_ylabel("reward")
    return _finish(plt, fig, ax, title, path)


def _finish(plt: Any, fig: Any, ax: Any, title: str, path: Path) -> Path:
    """Title, legend, layout; write the PNG and free the figure."""
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def eta_plot(path: Path, analysis: Any, title: str = "") -> Path | None:
    """Sorted eta of the non-constant inputs and of the features; driving force as lines."""
    plt = _pyplot()
    if plt is None:
        return None
    inputs = analysis.eta_inputs[analysis.input_nonconst].sort().values.numpy()
    feats = analysis.eta_features.numpy()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(range(len(inputs)), inputs, ".", ms=3, label="input (non-constant)")
    ax.plot(range(len(feats)), feats, "o-", ms=3, label="features")
    for name, eta in analysis.eta_driving_force.items():
        ax.axhline(eta, ls="--", lw=0.8, color="gray")
        ax.annotate(name, (0, eta), fontsize=7, color="gray", va="bottom")
    ax.axvline(analysis.k - 0.5, color="red", lw=0.8, label=f"k = {analysis.k}")
    ax.set_yscale("log")
    ax.set_xlabel("index (sorted for the inputs)")
    ax.set_ylabel("eta")
    return _finish(plt, fig, ax, title, path)


def slowness_heatmap(path: Path, eta_pixels: Tensor, shape: tuple[int, ...]) -> Path | None:
    """eta of every input pixel as an image (one panel per frame with the time frame)."""
    plt = _pyplot()
    if plt is None:
        return None
    eta = eta_pixels.reshape(shape).float()
    panels = [eta] if eta.ndim == 2 else [eta[0], eta[1]]
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.6), squeeze=False)
    for ax, img, name in zip(axes[0], panels, ("current", "previous"), strict=False):
        im = ax.imshow(img.numpy(), cmap="hot", vmin=0)
        ax.set_title(f"eta of the pixels ({name})" if len(panels) > 1 else "eta of the pixels")
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

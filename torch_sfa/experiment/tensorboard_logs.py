"""TensorBoard logs of the experiment, with CleanRL's tag names where they mean the same.

- ``charts/episodic_return`` (mean over runs; CleanRL's name),
  ``charts/episodic_return_{min,max,std}``: x = episodes per run.
- ``charts/SPS``: RL environment steps per second of rollout (CleanRL's name), x = episodes.
- ``optimizer/<stat>``: the policy search's ``stats()`` (FEM: step size, covariance trace,
  ...; the hill climber: its own), x = episodes.
- ``sfa/eta``: eta of output feature i at x = i (figure 4.1's curve); ``sfa/eta_driving_force/
  <name>``, ``sfa/eta_input_min``, ``sfa/k``.
- images ``env/frames`` and ``sfa/slowness_heatmap`` (figure 4.8); text ``config`` and
  ``correlation`` (markdown tables); ``add_hparams`` with the swept values.

A run resumed in its own dir opens the writer with ``purge_step`` at the first episode it
plays again: TensorBoard hides every point at that step or later written before (those of
generations after the checkpoint), so the resumed run shows no duplicates.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import Tensor
from torch.utils.tensorboard import SummaryWriter

from torch_sfa.experiment.checkpoint import flatten


def open_writer(log_dir: Path, purge_step: int | None = None) -> SummaryWriter:
    """One writer per job, in the job's output dir (one TensorBoard run per job); events at
    steps >= ``purge_step`` written before are hidden (a resumed run's own dir)."""
    return SummaryWriter(log_dir=str(log_dir), purge_step=purge_step)


def markdown_table(header: tuple[str, ...], rows: list[tuple[Any, ...]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def log_config(writer: SummaryWriter, config: Mapping) -> None:
    rows = [(f"`{k}`", f"`{v}`") for k, v in flatten(config).items()]
    writer.add_text("config", markdown_table(("key", "value"), rows), 0)


def correlation_markdown(correlation: Mapping[str, Mapping[str, Any]]) -> str:
    rows = [
        (name, c["feature"], f"{c['corr']:+.4f}", f"{abs(c['corr']):.4f}")
        for name, c in correlation.items()
    ]
    return markdown_table(("driving force", "feature", "r", "abs r"), rows)


def log_analysis(writer: SummaryWriter, analysis: Any, since: int = 0) -> None:
    """The slowness and correlation results of the SFA phase (``sfa/eta``: x = feature).

    ``since`` > 0 (a resume behind ``purge_step=since``) logs only the points the purge hid:
    the eta curve from feature ``since`` on; everything at step 0 is still there.
    """
    for i, eta in enumerate(analysis.eta_features.tolist()):
        if i >= since:
            writer.add_scalar("sfa/eta", eta, i)
    if since > 0:
        return
    for name, eta in analysis.eta_driving_force.items():
        writer.add_scalar(f"sfa/eta_driving_force/{name}", eta, 0)
    writer.add_scalar("sfa/eta_input_min", analysis.eta_input_min, 0)
    writer.add_scalar("sfa/k", analysis.k, 0)
    writer.add_histogram("sfa/eta_pixels", analysis.eta_pixels.float(), 0)
    writer.add_text("correlation", correlation_markdown(analysis.correlation), 0)


def _tiles(x: Tensor) -> Tensor:
    """(..., H, W) with a leading time-frame axis of 2 -> side by side (H, 2W + 1)."""
    if x.ndim == 3:  # (2, H, W): current frame, previous frame
        gap = torch.ones(x.shape[1], 1, dtype=x.dtype)
        return torch.cat([x[0], gap, x[1]], dim=-1)
    return x


def _upscale(img: Tensor, min_size: int = 128) -> Tensor:
    """Nearest-neighbour upscaling so tiny (5x5) images are visible in TensorBoard."""
    f = max(1, min_size // max(1, min(img.shape[-2:])))
    return img.repeat_interleave(f, -2).repeat_interleave(f, -1)


def heat_colors(x: Tensor) -> Tensor:
    """Values in [0, 1] (H, W) -> a black-red-yellow-white heat map (3, H, W)."""
    x = x.clamp(0, 1)
    return torch.stack([(3 * x).clamp(0, 1), (3 * x - 1).clamp(0, 1), (3 * x - 2).clamp(0, 1)])


def log_images(
    writer: SummaryWriter, frames: Tensor, eta_pixels: Tensor, shape: tuple[int, ...]
) -> None:
    """Environment frames (n, D) and the per-pixel slowness heat map (figure 4.8)."""
    if frames.numel():
        imgs = torch.stack([_tiles(f.reshape(shape).float().cpu()) for f in frames])
        writer.add_images("env/frames", _upscale(imgs).unsqueeze(1).clamp(0, 1), 0)
    eta = _tiles(eta_pixels.reshape(shape).float().cpu())
    heat = heat_colors(eta / eta.max().clamp(min=1e-12))
    writer.add_image("sfa/slowness_heatmap", _upscale(heat), 0)


def log_generation(
    writer: SummaryWriter,
    first_episode: int,
    returns: Tensor,
    stats: Mapping[str, float],
    steps_per_s: float,
) -> None:
    """One generation: returns (R, P) are episodes first_episode + 1 .. first_episode + P."""
    r = returns.float().cpu()
    for p in range(r.shape[1]):
        col, x = r[:, p], first_episode + p + 1
        writer.add_scalar("charts/episodic_return", float(col.mean()), x)
        writer.add_scalar("charts/episodic_return_min", float(col.min()), x)
        writer.add_scalar("charts/episodic_return_max", float(col.max()), x)
        writer.add_scalar("charts/episodic_return_std", float(col.std(correction=0)), x)
    x = first_episode + r.shape[1]
    writer.add_scalar("charts/SPS", steps_per_s, x)
    for k, v in stats.items():
        writer.add_scalar(f"optimizer/{k}", v, x)


def log_online(writer: SummaryWriter, first_episode: int, corr: Mapping[str, float]) -> None:
    """One generation's online measurement: the policy features' best |r| with each
    driving-force component (``online/corr/<name>``), at the generation's first episode."""
    for name, value in corr.items():
        writer.add_scalar(f"online/corr/{name}", value, first_episode)


def hparam_value(v: Any) -> int | float | str | bool:
    return v if isinstance(v, (int, float, str, bool)) else str(v)


def log_hparams(
    writer: SummaryWriter, hparams: Mapping[str, Any], metrics: Mapping[str, float]
) -> None:
    """HParams tab entry in the job's own run dir (run_name="."), so a sweep compares."""
    writer.add_hparams(
        {k: hparam_value(v) for k, v in hparams.items()},
        {f"hparam/{k}": float(v) for k, v in metrics.items()},
        run_name=".",
    )

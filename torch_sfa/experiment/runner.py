"""`run(cfg) -> metrics`: the whole experiment as a plain function of its config.

Order: validate the config (fails in a second, naming the key), set the thread count, find a
checkpoint when resuming, run or restore the SFA phase, run the RL phase with periodic
checkpoints, then write metrics.json, the figures, the TensorBoard hparams and a summary.
Every file goes to the job's output dir.
"""

from __future__ import annotations

import json
import logging
import math
import warnings
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

import torch_sfa.logging as tb
from torch_sfa import plots
from torch_sfa.config_checks import check_k, resolve_threads, validate
from torch_sfa.experiment import checkpoint, jobenv
from torch_sfa.experiment.metrics import summarize, summary_text
from torch_sfa.experiment.rl_phase import RlHistory, RlPhase
from torch_sfa.experiment.sfa_phase import pipeline_state, restore, sfa_phase
from torch_sfa.pipeline import make_env

log = logging.getLogger(__name__)


def _hparams(cfg: DictConfig) -> dict[str, Any]:
    """The values a sweep compares: the main knobs plus every key set on the command line."""
    keys = ["seed", "features.k", "rl.runs", "rl.episodes", "rl.popsize", "rl.episodes_per_sample"]
    keys += ["task.time_frame"]
    keys += ["task.image_size", "task.paddle_speed"] if cfg.task.name == "pong" else []
    keys += ["task.width", "task.height"] if cfg.task.name == "cartpole" else []
    out: dict[str, Any] = {
        "task": cfg.task.name,
        "features": cfg.features.name,
        "optimizer": str(cfg.optimizer._target_).rsplit(".", 1)[-1],
    }
    for key in keys + jobenv.swept_keys():
        if key in ("task", "features", "optimizer", "experiment", "sweep"):
            continue
        value = OmegaConf.select(cfg, key)
        if value is not None and not OmegaConf.is_config(value):
            out[key] = value
    return out


def _log_history(writer: Any, history: RlHistory, per_generation: int) -> None:
    """Re-log the generations of a resumed run, so its TensorBoard run is complete."""
    for g, returns in enumerate(history.returns):
        secs = history.rollout_seconds[g]
        tb.log_generation(
            writer,
            g * per_generation,
            returns,
            history.stats[g],
            history.steps[g] / max(secs, 1e-9),
        )


def _figures(out: Path, history: RlHistory, analysis: dict[str, Any], title: str, shape) -> None:
    if plots.reward_curve(out / "reward_curve.png", history.episode_returns(), title) is None:
        return
    plots.eta_plot(out / "eta.png", analysis, title)
    plots.slowness_heatmap(out / "slowness_heatmap.png", analysis["eta_pixels"], shape)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Run the experiment of ``cfg``; return its metrics (also in ``metrics.json``).

    A run stopped by ``rl.stop_after_episodes`` returns ``{"interrupted": True, ...}`` after
    writing its checkpoint; ``resume=true`` continues it.
    """
    device = validate(cfg)
    out = jobenv.output_dir(cfg)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(resolve_threads(cfg.threads, jobenv.parallel_jobs()))
    config = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(config, dict)

    probe = make_env(cfg.task, 1, device, seed=0)
    shape = tuple(probe.observation_shape)
    names = tuple(probe.driving_force_names)
    if cfg.features.stack is None:
        width = math.prod(shape) if cfg.features.source == "frames" else len(names)
        check_k(cfg.features.k, width, what=f"inputs ({cfg.features.source})")

    ckpt_path = checkpoint.find(cfg.resume, config, out, jobenv.outputs_root(cfg))
    if cfg.resume is not False and ckpt_path is None:
        warnings.warn("resume: no matching checkpoint found, starting afresh", stacklevel=2)
    title = f"{cfg.task.name} / {cfg.features.name}"
    log.info("%s on %s, outputs in %s", title, device, out)
    writer = tb.open_writer(out)
    try:
        ckpt = None
        if ckpt_path is not None:
            ckpt = checkpoint.load(ckpt_path)
            checkpoint.check_compatible(ckpt, config, ckpt_path)
            analysis, fit_seconds = ckpt["analysis"], float(ckpt["fit_seconds"])
            features = restore(cfg, device, ckpt["pipeline"], analysis)
            log.info("resuming from %s (generation %d)", ckpt_path, ckpt["rl"]["generation"])
        else:
            result = sfa_phase(cfg, device, names)
            features, analysis, fit_seconds = result.features, result.analysis, result.fit_seconds
        tb.log_config(writer, config)
        tb.log_analysis(writer, analysis)
        tb.log_images(writer, analysis["sample_frames"], analysis["eta_pixels"], shape)

        rl = RlPhase(cfg, features, device)
        if ckpt is not None:
            rl.load_state_dict(ckpt["rl"])
            checkpoint.restore_rng(ckpt["rng"])
            _log_history(writer, rl.history, rl.episodes_per_generation)

        def save() -> None:
            checkpoint.save(
                out / checkpoint.FILENAME,
                {
                    "config": config,
                    "pipeline": pipeline_state(features),
                    "analysis": analysis,
                    "fit_seconds": fit_seconds,
                    "rl": rl.state_dict(),
                },
            )

        def on_generation(history: RlHistory, returns: torch.Tensor) -> None:
            g = history.generation - 1
            secs = max(history.rollout_seconds[g], 1e-9)
            tb.log_generation(
                writer,
                g * rl.episodes_per_generation,
                returns,
                history.stats[g],
                history.steps[g] / secs,
            )

        save()  # after the SFA phase: a resumed run never refits
        finished = rl.run(on_generation, save, cfg.rl.stop_after_episodes)
        if not finished:
            done = rl.history.generation * rl.episodes_per_generation
            tqdm.write(f"stopped after {done} episodes; continue with resume=true ({out})")
            return {"interrupted": True, "episodes_done": done, "checkpoint": str(out)}

        metrics = summarize(rl.history, analysis, fit_seconds)
        metrics.update(device=str(device), torch_threads=torch.get_num_threads())
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        tb.log_hparams(
            writer,
            _hparams(cfg),
            {k: metrics[k] for k in ("final_reward", "last10_reward", "best_reward")},
        )
        if cfg.logging.figures:
            _figures(out, rl.history, analysis, title, shape)
    finally:
        writer.close()
    text = summary_text(metrics, title, str(out))
    if jobenv.under_hydra():
        log.info("\n%s", text)  # Hydra's logging: the terminal and the job's log file
    else:
        print(text)
    return metrics

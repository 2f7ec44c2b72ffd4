"""``run(cfg) -> metrics``: the whole experiment; the config stops here.

``run`` turns the config into an ``Experiment`` (``build``: every value checked, every object
probed, in about a second), then ``run_experiment`` does the work with objects only: lock the
run dir, find a checkpoint when resuming, run or restore the SFA phase, run the RL phase with
periodic checkpoints (also on Ctrl-C and SIGTERM), then write metrics.json, the figures, the
TensorBoard hparams and a summary. Every file goes to the job's output dir.
"""

from __future__ import annotations

import json
import logging
import time
import warnings
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig
from tqdm.auto import tqdm

from torch_sfa import plots
from torch_sfa.experiment import checkpoint, jobenv, run_dir
from torch_sfa.experiment import tensorboard_logs as tb
from torch_sfa.experiment.build import build
from torch_sfa.experiment.metrics import summarize, summary_text
from torch_sfa.experiment.online_phase import OnlineLearner
from torch_sfa.experiment.rl_phase import RlHistory, RlPhase
from torch_sfa.experiment.sfa_phase import (
    SfaAnalysis,
    pipeline_state,
    restore_features,
    run_sfa_phase,
)
from torch_sfa.experiment.spec import Experiment
from torch_sfa.seeding import derive_seed

log = logging.getLogger(__name__)


def _log_history(writer: Any, history: RlHistory, per_generation: int) -> None:
    """Re-log the generations of a run resumed in a new dir, so its TensorBoard is complete."""
    for g, returns in enumerate(history.returns):
        secs = history.rollout_seconds[g]
        steps_per_s = history.steps[g] / max(secs, 1e-9)
        tb.log_generation(writer, g * per_generation, returns, history.stats[g], steps_per_s)
        if g < len(history.online):
            tb.log_online(writer, g * per_generation, history.online[g])


def _figures(out: Path, history: RlHistory, analysis: SfaAnalysis, title: str, shape) -> None:
    if plots.reward_curve(out / "reward_curve.png", history.episode_returns(), title) is None:
        return
    plots.eta_plot(out / "eta.png", analysis, title)
    plots.slowness_heatmap(out / "slowness_heatmap.png", analysis.eta_pixels, shape)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Run the experiment of ``cfg``; return its metrics (also in ``metrics.json``).

    A run stopped by ``rl.stop_after_episodes`` returns ``{"interrupted": True, ...}`` after
    writing its checkpoint; ``resume=true`` continues it.

    Args:
        cfg: the composed config (``conf/config.yaml`` and overrides; what ``train.py``
            gets from Hydra). Outside Hydra set ``paths.output_dir``.

    Returns:
        The metrics: ``final_reward``, ``last500_reward``, ``reward_curve``,
        ``correlation``, ``eta_features``, ``k``, timings, ... (metrics.json's keys).

    Raises:
        torch_sfa.errors.ConfigError: a bad config value, an unknown key, an unreadable
            checkpoint or a run dir in use by another job, naming the dotted key.
        torch_sfa.experiment.run_dir.Preempted: on SIGTERM, after the checkpoint
            (``train.py`` exits with 143).
    """
    return run_experiment(build(cfg))


def run_experiment(exp: Experiment) -> dict[str, Any]:
    """Run a built ``Experiment`` (see ``run``): lock the run dir, resume if asked, the SFA
    phase, the RL phase, then the outputs (TensorBoard, metrics.json, checkpoint, PNGs).

    Args:
        exp: the typed experiment from `build`.

    Returns:
        The metrics, as `run`.
    """
    out = exp.output_dir
    with run_dir.locked(out), run_dir.on_signals():
        try:
            return _run_locked(exp, out)
        except run_dir.Preempted:
            tqdm.write(f"preempted: checkpoint saved; continue with resume=true ({out})")
            raise


def _load_checkpoint(exp: Experiment, path: Path) -> dict[str, Any]:
    ckpt = checkpoint.load(path)
    checkpoint.check_compatible(ckpt, exp.config, path, exp.rl.episodes_per_generation)
    return ckpt


def _run_locked(exp: Experiment, out: Path) -> dict[str, Any]:
    torch.set_num_threads(exp.threads)
    ckpt_path = checkpoint.find(exp.resume, exp.config, out, exp.outputs_root)
    if exp.resume is not False and ckpt_path is None:
        warnings.warn("resume: no matching checkpoint found, starting afresh", stacklevel=2)
    ckpt = _load_checkpoint(exp, ckpt_path) if ckpt_path is not None else None
    log.info("%s on %s, outputs in %s", exp.title, exp.device, out)

    per_gen = exp.rl.episodes_per_generation
    done_generations = int(ckpt["rl"]["history"]["generation"]) if ckpt else 0
    same_dir = ckpt_path is not None and ckpt_path.parent.resolve() == out.resolve()
    # Resumed in its own dir: hide what was logged after the checkpoint, from the first
    # episode played again on (no duplicates); step-0 logs stay.
    purge_step = done_generations * per_gen + 1 if same_dir else None
    writer = tb.open_writer(out, purge_step=purge_step)
    try:
        if ckpt is not None:
            analysis = SfaAnalysis.from_state_dict(ckpt["analysis"])
            sfa_seconds = None  # measured by the run that fitted it
            features = restore_features(exp, ckpt["pipeline"])
            log.info("resuming from %s (generation %d)", ckpt_path, done_generations)
        else:
            t0 = time.perf_counter()
            features, analysis = run_sfa_phase(exp)
            sfa_seconds = time.perf_counter() - t0
        if purge_step is None:
            tb.log_config(writer, exp.config)
            tb.log_analysis(writer, analysis)
            tb.log_images(writer, analysis.sample_frames, analysis.eta_pixels, exp.task.frame_shape)
        else:
            tb.log_analysis(writer, analysis, since=purge_step)

        env = exp.task.make_env(exp.rl.runs * per_gen, exp.device, derive_seed(exp.seed, "rl-env"))
        learner = None
        if exp.online.frames:
            learner = OnlineLearner(
                features,
                exp.task,
                exp.online,
                seed=exp.seed,
                device=exp.device,
                source=exp.features.source,
                stepping=exp.stepping,
            )
        rl = RlPhase(
            features,
            env,
            exp.optimizer,
            exp.rl,
            seed=exp.seed,
            source=exp.features.source,
            device=exp.device,
            progress=exp.logging.progress,
            stepping=exp.stepping,
            drift=exp.task.drift,
            learner=learner,
        )
        if ckpt is not None:
            rl.load_state_dict(ckpt["rl"])
            checkpoint.restore_rng(ckpt["rng"])
            if not same_dir:
                _log_history(writer, rl.history, per_gen)

        def save() -> None:
            payload = {
                "config": exp.config,
                "pipeline": pipeline_state(features),
                "analysis": analysis.state_dict(),
                "rl": rl.state_dict(),
            }
            checkpoint.save(out, payload)

        def on_generation(history: RlHistory, returns: torch.Tensor) -> None:
            g = history.generation - 1
            secs = max(history.rollout_seconds[g], 1e-9)
            sps = history.steps[g] / secs
            tb.log_generation(writer, g * per_gen, returns, history.stats[g], sps)
            if history.online:
                tb.log_online(writer, g * per_gen, history.online[g])

        save()  # after the SFA phase: a resumed run never refits
        if not rl.run(on_generation, save):
            done = rl.episodes_done
            tqdm.write(f"stopped after {done} episodes; continue with resume=true ({out})")
            return {"interrupted": True, "episodes_done": done, "checkpoint": str(out)}

        metrics = summarize(rl.history, analysis)
        metrics.update(
            device=str(exp.device),
            torch_threads=torch.get_num_threads(),
            sfa_seconds=sfa_seconds,  # collect + fit + analysis (null after a resume)
            frames_collected=analysis.frames_collected,
        )
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        scores = {k: metrics[k] for k in ("final_reward", "last10_reward", "best_reward")}
        tb.log_hparams(writer, exp.hparams, scores)
        if exp.logging.figures:
            _figures(out, rl.history, analysis, exp.title, exp.task.frame_shape)
    finally:
        writer.close()
    text = summary_text(metrics, exp.title, str(out))
    if jobenv.under_hydra():
        log.info("\n%s", text)  # Hydra's logging: the terminal and the job's log file
    else:
        print(text)
    return metrics

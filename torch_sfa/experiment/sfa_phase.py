"""The SFA phase (thesis section 3.2): random-walk data, fitting, slowness and correlation.

`sfa_phase(cfg, device)` collects random-walk frames from a batch of environments, fits the
`features` stack layer by layer, measures eta of every input (pixel or driving-force
component), of each driving-force component and of each output feature, picks the k
features for the policy, and correlates all outputs with the driving force on fresh data.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from torch import Tensor, nn
from tqdm.auto import tqdm

from torch_sfa.config_checks import ConfigError, check_k
from torch_sfa.fitting import fit, leaves
from torch_sfa.pipeline import (
    PolicyFeatures,
    build_stack,
    derive_seed,
    make_env,
    standardization,
    step_threads,
)

log = logging.getLogger(__name__)
CONSTANT_VAR = 1e-10  # a column whose variance is below this carries no information


@dataclass
class Data:
    """One random-walk data set: what the stack reads, plus frames and driving force."""

    inputs: Tensor  # (B, T, D) frames or (B, T, F) driving force, as features.source says
    frames: Tensor  # (B, T, prod(observation_shape))
    driving_force: Tensor  # (B, T, F)
    starts: Tensor  # (B, T) bool episode starts


AIM_KEYS = ("aim_prob", "aim_spread")  # task.walk keys that go to AimedWalk, not RandomWalk


def walk_kwargs(task: DictConfig) -> dict[str, float]:
    """Walk keyword arguments from ``task.walk`` (null values: the default)."""
    walk = OmegaConf.to_container(task.walk, resolve=True) if task.get("walk") else {}
    return {k: float(v) for k, v in walk.items() if v is not None}


def make_walk(task: DictConfig, seed: int) -> Callable[[Tensor, Any], Tensor]:
    """The SFA phase's policy: ``RandomWalk``, wrapped in ``AimedWalk`` when
    ``task.walk.aim_prob`` > 0 (Pong: return a share of the balls, docs/results.md)."""
    from torch_sfa.envs import AimedWalk, RandomWalk

    kwargs = walk_kwargs(task)
    aim = {k: kwargs.pop(k) for k in AIM_KEYS if k in kwargs}
    walk = RandomWalk(**kwargs, seed=seed + 1)
    if not aim.get("aim_prob"):
        return walk
    return AimedWalk(walk, **aim, seed=seed + 2)


def collect_data(cfg: DictConfig, device: torch.device, frames: int, tag: str) -> Data:
    """Random-walk data of ``frames`` frames in total from ``collect.envs`` environments."""
    from torch_sfa.envs import collect

    envs = int(cfg.collect.envs)
    steps = frames // envs
    seed = derive_seed(cfg.seed, tag)
    env = make_env(cfg.task, envs, device, seed)
    with tqdm(
        total=steps * envs,
        desc=f"collect ({tag})",
        unit="frame",
        disable=not cfg.logging.progress,
    ) as bar:
        walk = make_walk(cfg.task, seed)

        def policy(obs: Tensor, env: Any) -> Tensor:
            bar.update(envs)
            return walk(obs, env)

        with step_threads(cfg, device):
            got = collect(env, steps, policy, seed=seed)
    df = got.driving_force.to(torch.float32)
    fr = got.frames.to(torch.float32)
    source = fr if cfg.features.source == "frames" else df
    return Data(inputs=source, frames=fr, driving_force=df, starts=got.episode_starts.bool())


def eta_of(y: Tensor, starts: Tensor) -> tuple[Tensor, Tensor]:
    """eta per column of ``y`` (B, T, K), and a mask of the non-constant columns.

    Constant columns get eta 0 (as the constant border pixels in figure 4.8).
    """
    from torch_sfa import slowness

    var = y.reshape(-1, y.shape[-1]).double().var(0, correction=0)
    nonconst = var > CONSTANT_VAR * var.max().clamp(min=1.0)
    _, eta = slowness(y, episode_starts=starts)
    eta = torch.nan_to_num(eta.double(), nan=0.0, posinf=0.0).where(nonconst, torch.zeros_like(var))
    return eta.float().cpu(), nonconst.cpu()


def choose_k(k: Any, eta: Tensor, nonconst: Tensor, eta_input_min: float) -> int:
    """The number of policy features: an int, all non-constant ones, or the section 4.1 rule."""
    available = int(nonconst.sum())
    if k == "all":
        return max(1, available)
    if k == "auto":
        slower = int(((eta < eta_input_min) & nonconst).sum())
        return max(1, slower)
    check_k(k, available, what="non-constant features")
    return int(k)


def select(eta: Tensor, nonconst: Tensor, k: int, how: str) -> Tensor:
    """Indices of the k chosen columns: the slowest, or the first, non-constant ones."""
    idx = torch.arange(eta.numel())
    keep = idx[nonconst]
    if how == "slowest":
        keep = keep[torch.argsort(eta[nonconst], stable=True)]
    return keep[:k]


@dataclass
class SfaResult:
    stack: nn.Module
    features: PolicyFeatures
    analysis: dict[str, Any]
    fit_seconds: float


def _outputs(stack: nn.Module, x: Tensor) -> Tensor:
    with torch.no_grad():
        return stack.eval()(x)


def fit_stack(cfg: DictConfig, data: Data, device: torch.device) -> tuple[nn.Module, float]:
    """Fit the `features` stack on the collected data with `torch_sfa.fit`; return it (eval
    mode) and the seconds. The progress bar counts fitted layers."""
    stack = build_stack(cfg.features, seed=derive_seed(cfg.seed, "stack")).to(device)
    t0 = time.perf_counter()
    total = sum(callable(getattr(m, "partial_fit", None)) for m in leaves(stack))
    with tqdm(total=total, desc="fit", unit="layer", disable=not cfg.logging.progress) as bar:

        def done(i: int, m: nn.Module) -> None:
            bar.update(1)
            bar.set_postfix(layer=f"{i}:{type(m).__name__}")

        fit(stack, data.inputs, episode_starts=data.starts, on_layer=done)
    return stack, time.perf_counter() - t0


def sfa_phase(cfg: DictConfig, device: torch.device, names: tuple[str, ...]) -> SfaResult:
    """Run the whole SFA phase and the analyses; ``names`` are the driving-force names."""
    from torch_sfa.analysis import best_correlations

    train = collect_data(cfg, device, int(cfg.collect.frames), "collect")
    stack, fit_seconds = fit_stack(cfg, train, device)

    eta_pixels, _ = eta_of(train.frames, train.starts)
    eta_inputs, input_nonconst = eta_of(train.inputs, train.starts)
    eta_df, _ = eta_of(train.driving_force, train.starts)
    y = _outputs(stack, train.inputs)
    eta_features, feat_nonconst = eta_of(y, train.starts)
    if not bool(input_nonconst.any()):
        raise ConfigError("task", dict(cfg.task), "gives constant inputs: nothing to learn from")
    eta_input_min = float(eta_inputs[input_nonconst].min())
    k = choose_k(cfg.features.k, eta_features, feat_nonconst, eta_input_min)
    index = select(eta_features, feat_nonconst, k, cfg.features.select)
    mean, std = standardization(y.index_select(-1, index.to(y.device)), cfg.features.standardize)
    features = PolicyFeatures(
        stack, index.to(device), mean, std, noise_std=float(cfg.features.rl_noise_std)
    )

    fresh = collect_data(cfg, device, int(cfg.analysis.frames), "analysis")
    y_fresh = _outputs(stack, fresh.inputs)
    best_idx, best_corr = best_correlations(y_fresh, fresh.driving_force)
    correlation = {
        name: {"feature": int(i), "corr": float(r)}
        for name, i, r in zip(names, best_idx.tolist(), best_corr.tolist(), strict=True)
    }
    n_frames = int(cfg.logging.frames)
    analysis = {
        "eta_pixels": eta_pixels,
        "eta_inputs": eta_inputs,
        "input_nonconst": input_nonconst,
        "eta_input_min": eta_input_min,
        "eta_features": eta_features,
        "eta_driving_force": {n: float(e) for n, e in zip(names, eta_df.tolist(), strict=True)},
        "num_features": int(y.shape[-1]),
        "k": k,
        "selected": index.tolist(),
        "correlation": correlation,
        "sample_frames": train.frames[0, :n_frames].cpu(),
        "frames_collected": int(train.frames.shape[0] * train.frames.shape[1]),
    }
    return SfaResult(stack=stack, features=features, analysis=analysis, fit_seconds=fit_seconds)


def restore(
    cfg: DictConfig, device: torch.device, saved: dict[str, Any], analysis: dict[str, Any]
) -> PolicyFeatures:
    """Rebuild the fitted policy features from a checkpoint without refitting."""
    stack = build_stack(cfg.features, seed=derive_seed(cfg.seed, "stack"))
    if saved["stack"] is not None:
        stack.load_state_dict(saved["stack"])
    stack = stack.to(device).eval()
    return PolicyFeatures(
        stack,
        saved["index"].to(device),
        saved["mean"].to(device),
        saved["std"].to(device),
        noise_std=float(cfg.features.rl_noise_std),
    )


def pipeline_state(features: PolicyFeatures) -> dict[str, Any]:
    """What `restore` needs: the stack's state_dict and the selection/standardization."""
    stack_state = None if isinstance(features.stack, nn.Identity) else features.stack.state_dict()
    return {
        "stack": stack_state,
        "index": features.index.cpu(),
        "mean": features.mean.cpu(),
        "std": features.std.cpu(),
    }

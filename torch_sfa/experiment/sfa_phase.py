"""The SFA phase (thesis section 3.2): random-walk data, fitting, slowness and correlation.

Plain functions of typed arguments, callable from a test, a benchmark or a notebook:

- ``collect_walk_data(task, frames=..., envs=..., seed=..., device=...) -> Data``: random-walk
  frames and driving force of a batch of environments;
- ``fit_stack(stack, data) -> seconds``: ``torch_sfa.fit`` with a progress bar;
- ``fit_policy_features(stack, train, fresh, ...) -> (PolicyFeatures, SfaAnalysis)``: eta of
  every input, driving-force component and output, the k policy features, and the
  correlation of every output with the driving force on fresh data.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn
from tqdm.auto import tqdm

from torch_sfa.errors import ConfigError
from torch_sfa.experiment.features import PolicyFeatures, standardization
from torch_sfa.seeding import derive_seed

CONSTANT_VAR = 1e-10  # a column whose variance is below this carries no information


@dataclass
class Data:
    """One random-walk data set: what the stack reads, plus frames and driving force."""

    inputs: Tensor  # (B, T, D) frames or (B, T, F) driving force, as the source says
    frames: Tensor  # (B, T, prod(observation_shape))
    driving_force: Tensor  # (B, T, F)
    starts: Tensor  # (B, T) bool episode starts


def collect_walk_data(
    task: Any,
    *,
    frames: int,
    envs: int,
    seed: int,
    device: torch.device | str = "cpu",
    source: str = "frames",
    tag: str = "collect",
    progress: bool = False,
    stepping: Callable[[], Any] = nullcontext,
) -> Data:
    """``frames`` random-walk frames in total from ``envs`` environments of ``task`` (an
    ``experiment.build.Task``), seeded by ``derive_seed(seed, tag)``; ``stepping()`` is the
    context the environments are stepped in (e.g. a thread limit)."""
    from torch_sfa.envs import collect

    steps = frames // envs
    run_seed = derive_seed(seed, tag)
    env = task.make_env(envs, torch.device(device), run_seed)
    bar = tqdm(total=steps * envs, desc=f"collect ({tag})", unit="frame", disable=not progress)
    with bar:
        walk = task.walk.make(run_seed)

        def policy(obs: Tensor, env: Any) -> Tensor:
            bar.update(envs)
            return walk(obs, env)

        with stepping():
            got = collect(env, steps, policy, seed=run_seed)
    df = got.driving_force.to(torch.float32)
    fr = got.frames.to(torch.float32)
    inputs = fr if source == "frames" else df
    return Data(inputs=inputs, frames=fr, driving_force=df, starts=got.episode_starts.bool())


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


def choose_k(k: int | str, eta: Tensor, nonconst: Tensor, eta_input_min: float) -> int:
    """The number of policy features: an int, all non-constant ones, or the section 4.1 rule."""
    available = int(nonconst.sum())
    if k == "all":
        return max(1, available)
    if k == "auto":
        return max(1, int(((eta < eta_input_min) & nonconst).sum()))
    if int(k) > available:
        why = f"is larger than the {available} non-constant features fitted"
        raise ConfigError("features.k", k, why)
    return int(k)


def select(eta: Tensor, nonconst: Tensor, k: int, how: str) -> Tensor:
    """Indices of the k chosen columns: the slowest, or the first, non-constant ones."""
    idx = torch.arange(eta.numel())
    keep = idx[nonconst]
    if how == "slowest":
        keep = keep[torch.argsort(eta[nonconst], stable=True)]
    return keep[:k]


@dataclass
class SfaAnalysis:
    """What the SFA phase measured (tensors on the CPU). ``to_json()`` is metrics.json's part,
    ``state_dict()`` the checkpoint's (tensors and plain values only)."""

    eta_pixels: Tensor  # (D,) eta of every pixel of the training frames (0: constant)
    eta_inputs: Tensor  # (D,) eta of every stack input (pixels or driving force)
    input_nonconst: Tensor  # (D,) bool
    eta_input_min: float  # the slowest non-constant input
    eta_features: Tensor  # (M,) eta of every output feature, in output order
    eta_driving_force: dict[str, float]
    num_features: int
    k: int
    selected: list[int]  # the k policy features (output indices)
    correlation: dict[str, dict[str, float | int]]  # {name: {"feature": i, "corr": r}}
    sample_frames: Tensor  # (n, D) the first training frames, for TensorBoard (a copy)
    frames_collected: int
    fit_seconds: float

    def to_json(self) -> dict[str, Any]:
        return {
            "correlation": {k: dict(v) for k, v in self.correlation.items()},
            "eta_features": [float(e) for e in self.eta_features.tolist()],
            "eta_driving_force": dict(self.eta_driving_force),
            "eta_input_min": float(self.eta_input_min),
            "k": int(self.k),
            "selected_features": list(self.selected),
            "num_features": int(self.num_features),
            "fit_seconds": float(self.fit_seconds),
        }

    def state_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> SfaAnalysis:
        names = {f.name for f in dataclasses.fields(cls)}
        missing = names - set(state)
        if missing:
            raise KeyError(f"SfaAnalysis: missing {sorted(missing)}")
        return cls(**{k: state[k] for k in names})


def _outputs(stack: nn.Module, x: Tensor) -> Tensor:
    with torch.no_grad():
        return stack.eval()(x)


def fit_stack(stack: nn.Module, data: Data, *, progress: bool = False) -> float:
    """Fit ``stack`` layer by layer on ``data.inputs`` with ``torch_sfa.fit``; return the
    seconds. The progress bar counts fitted layers."""
    from torch_sfa import fit, is_fittable
    from torch_sfa.fitting import leaves

    t0 = time.perf_counter()
    total = sum(is_fittable(m) for m in leaves(stack))
    with tqdm(total=total, desc="fit", unit="layer", disable=not progress) as bar:

        def done(i: int, m: nn.Module) -> None:
            bar.update(1)
            bar.set_postfix(layer=f"{i}:{type(m).__name__}")

        fit(stack, data.inputs, episode_starts=data.starts, on_layer=done)
    return time.perf_counter() - t0


def fit_policy_features(
    stack: nn.Module,
    train: Data,
    fresh: Data,
    *,
    names: tuple[str, ...],
    k: int | str = 8,
    select_by: str = "slowest",
    standardize: bool = True,
    rl_noise_std: float = 0.0,
    sample_frames: int = 16,
    fit_seconds: float = 0.0,
) -> tuple[PolicyFeatures, SfaAnalysis]:
    """The policy features of a fitted ``stack`` and the analysis of the SFA phase.

    eta on ``train`` (inputs, pixels, driving force, outputs), the k policy features
    (``k`` int, ``auto`` or ``all``; the slowest or the first), standardized on ``train``,
    and each driving-force component's best-correlated output on ``fresh``.
    """
    from torch_sfa.analysis import best_correlations

    eta_pixels, _ = eta_of(train.frames, train.starts)
    eta_inputs, input_nonconst = eta_of(train.inputs, train.starts)
    eta_df, _ = eta_of(train.driving_force, train.starts)
    y = _outputs(stack, train.inputs)
    eta_features, feat_nonconst = eta_of(y, train.starts)
    if not bool(input_nonconst.any()):
        raise ConfigError("task", names, "gives constant inputs: nothing to learn from")
    eta_input_min = float(eta_inputs[input_nonconst].min())
    chosen = choose_k(k, eta_features, feat_nonconst, eta_input_min)
    index = select(eta_features, feat_nonconst, chosen, select_by)
    device = y.device
    mean, std = standardization(y.index_select(-1, index.to(device)), standardize)
    features = PolicyFeatures(stack, index.to(device), mean, std, noise_std=rl_noise_std)

    y_fresh = _outputs(stack, fresh.inputs)
    best_idx, best_corr = best_correlations(y_fresh, fresh.driving_force)
    correlation = {
        name: {"feature": int(i), "corr": float(r)}
        for name, i, r in zip(names, best_idx.tolist(), best_corr.tolist(), strict=True)
    }
    analysis = SfaAnalysis(
        eta_pixels=eta_pixels,
        eta_inputs=eta_inputs,
        input_nonconst=input_nonconst,
        eta_input_min=eta_input_min,
        eta_features=eta_features,
        eta_driving_force={n: float(e) for n, e in zip(names, eta_df.tolist(), strict=True)},
        num_features=int(y.shape[-1]),
        k=chosen,
        selected=index.tolist(),
        correlation=correlation,
        sample_frames=train.frames[0, :sample_frames].cpu().clone(),
        frames_collected=int(train.frames.shape[0] * train.frames.shape[1]),
        fit_seconds=float(fit_seconds),
    )
    return features, analysis


def experiment_walk_data(
    exp: Any, tag: str = "collect", frames: int | None = None, progress: bool = False
) -> Data:
    """An ``Experiment``'s random-walk data: ``collect.frames`` for tag "collect" (the
    training set), ``analysis.frames`` for tag "analysis" (the fresh set), unless ``frames``
    is given; seeded, sourced and stepped as in a run."""
    if frames is None:
        frames = exp.collect.frames if tag == "collect" else exp.analysis.frames
    return collect_walk_data(
        exp.task,
        frames=frames,
        envs=exp.collect.envs,
        seed=exp.seed,
        device=exp.device,
        source=exp.features.source,
        tag=tag,
        progress=progress,
        stepping=exp.stepping,
    )


def experiment_policy_features(
    exp: Any, stack: nn.Module, train: Data, fresh: Data, fit_seconds: float = 0.0
) -> tuple[PolicyFeatures, SfaAnalysis]:
    """``fit_policy_features`` with an ``Experiment``'s feature and logging settings."""
    f = exp.features
    return fit_policy_features(
        stack,
        train,
        fresh,
        names=exp.task.driving_force_names,
        k=f.k,
        select_by=f.select,
        standardize=f.standardize,
        rl_noise_std=f.rl_noise_std,
        sample_frames=exp.logging.frames,
        fit_seconds=fit_seconds,
    )


def run_sfa_phase(exp: Any) -> tuple[PolicyFeatures, SfaAnalysis]:
    """The whole SFA phase of an ``Experiment``: collect, fit, analyse."""
    progress = exp.logging.progress
    train = experiment_walk_data(exp, "collect", progress=progress)
    stack = make_stack(exp).to(exp.device)
    fit_seconds = fit_stack(stack, train, progress=progress)
    fresh = experiment_walk_data(exp, "analysis", progress=progress)
    return experiment_policy_features(exp, stack, train, fresh, fit_seconds)


def make_stack(exp: Any) -> nn.Module:
    """The unfitted stack of an ``Experiment`` (identity without one), seeded as always."""
    factory = exp.features.stack
    return nn.Identity() if factory is None else factory(derive_seed(exp.seed, "stack"))


def restore_features(exp: Any, saved: dict[str, Any]) -> PolicyFeatures:
    """Rebuild the fitted policy features from a checkpoint's ``pipeline`` without refitting."""
    stack = make_stack(exp)
    if saved["stack"] is not None:
        stack.load_state_dict(saved["stack"])
    stack = stack.to(exp.device).eval()
    return PolicyFeatures(
        stack,
        saved["index"].to(exp.device),
        saved["mean"].to(exp.device),
        saved["std"].to(exp.device),
        noise_std=exp.features.rl_noise_std,
    )


def pipeline_state(features: PolicyFeatures) -> dict[str, Any]:
    """What ``restore_features`` needs: the stack's state_dict and the selection buffers."""
    stack = features.stack
    stack_state = None if isinstance(stack, nn.Identity) else stack.state_dict()
    return {"stack": stack_state, **features.selection_state()}

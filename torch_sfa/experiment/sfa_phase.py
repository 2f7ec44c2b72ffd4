"""The SFA phase (thesis section 3.2): random-walk data, fitting, slowness and correlation.

Plain functions of typed arguments, callable from a test, a benchmark or a notebook:

- ``collect_walk_data(task, frames=..., envs=..., seed=..., device=...) -> Data``: random-walk
  frames and driving force of a batch of environments;
- ``fit_stack(stack, data) -> seconds``: ``torch_sfa.fit`` with a progress bar;
- ``fit_policy_features(stack, train, fresh, ...) -> (PolicyFeatures, SfaAnalysis)``: eta of
  every input, driving-force component and output, the k policy features, and the
  correlation of every output with the driving force on fresh data;
  the same from ``WalkStream``s (``walk_stream.py``) in one pass over each, with running
  statistics (``torch_sfa.analysis.SlownessStats``, ``CorrelationStats``) instead of the data.

``run_sfa_phase(exp)`` holds the walk in memory, or streams it when ``collect.stream`` says
so (``auto``: when the training and analysis frames would take more than 2 GiB).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn
from tqdm.auto import tqdm

from torch_sfa.analysis import CorrelationStats, SlownessStats, best_of
from torch_sfa.errors import ConfigError
from torch_sfa.experiment.features import PolicyFeatures, scaling, standardization, unit_scaling
from torch_sfa.experiment.walk_stream import WalkChunk, WalkStream, should_stream, walk_bytes
from torch_sfa.seeding import derive_seed

CONSTANT_VAR = 1e-10  # a column whose variance is below this carries no information


@dataclass
class Data:
    """One random-walk data set: what the stack reads, plus frames and driving force.

    Attributes:
        inputs: ``(B, T, D)`` frames or ``(B, T, F)`` driving force, as the source says.
        frames: ``(B, T, prod(observation_shape))``.
        driving_force: ``(B, T, F)``.
        starts: ``(B, T)`` bool episode starts.
    """

    inputs: Tensor  # (B, T, D) frames or (B, T, F) driving force, as the source says
    frames: Tensor  # (B, T, prod(observation_shape))
    driving_force: Tensor  # (B, T, F)
    starts: Tensor  # (B, T) bool episode starts

    @classmethod
    def of(cls, got: Any, source: str) -> Data:
        """The float32 `Data` of what `torch_sfa.envs.collect` returned."""
        df = got.driving_force.to(torch.float32)
        fr = got.frames.to(torch.float32)
        inputs = fr if source == "frames" else df
        return cls(inputs=inputs, frames=fr, driving_force=df, starts=got.episode_starts.bool())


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
    context the environments are stepped in (e.g. a thread limit).

    Args:
        task: the experiment's task (``Experiment.task``): ``make_env`` and ``walk``.
        frames: total frames over all environments (each runs ``frames // envs`` steps).
        envs: B, the environments (independent sequences).
        seed: the run's seed; the data's own is derived from it and ``tag``.
        device: where the environments run and the data live.
        source: ``"frames"`` or ``"driving_force"``, what ``Data.inputs`` holds.
        tag: names the data set (``"collect"`` for training, ``"analysis"`` for the
            fresh frames), so that each gets its own seed.
        progress: show a tqdm bar.
        stepping: a context manager factory the stepping runs in.

    Returns:
        The `Data`, float32.
    """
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
    return Data.of(got, source)


def eta_of(y: Tensor, starts: Tensor) -> tuple[Tensor, Tensor]:
    """eta per column of ``y`` (B, T, K), and a mask of the non-constant columns.

    Constant columns get eta 0 (as the constant border pixels in figure 4.8).
    """
    from torch_sfa import slowness

    var = y.reshape(-1, y.shape[-1]).double().var(0, correction=0)
    _, eta = slowness(y, episode_starts=starts)
    return _eta_columns(var, eta)


def eta_of_stats(stats: SlownessStats, dtype: torch.dtype = torch.float32) -> tuple[Tensor, Tensor]:
    """``eta_of`` from running statistics; eta is rounded to ``dtype`` first, as
    ``slowness`` returns it in the data's dtype."""
    _, eta = stats.slowness()
    return _eta_columns(stats.var, eta.to(dtype))


def _eta_columns(var: Tensor, eta: Tensor) -> tuple[Tensor, Tensor]:
    """eta (CPU float32) with 0 for the constant columns (variance ``var`` below
    ``CONSTANT_VAR`` of the largest, or 1) and for NaN/inf, and the non-constant mask."""
    nonconst = var > CONSTANT_VAR * var.max().clamp(min=1.0)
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
    ``state_dict()`` the checkpoint's (tensors and plain values only).

    Attributes:
        eta_pixels: ``(D,)`` eta of every pixel of the training frames (0: constant).
        eta_inputs: ``(D,)`` eta of every stack input (pixels or driving force).
        input_nonconst: ``(D,)`` bool, the non-constant inputs.
        eta_input_min: the eta of the slowest non-constant input.
        eta_features: ``(M,)`` eta of every output feature, in output order.
        eta_driving_force: eta of each driving-force component, by name.
        num_features: M.
        k: the number of policy features.
        selected: the k policy features (output indices).
        correlation: ``{name: {"feature": i, "corr": r}}``, the best output per component
            on the fresh data.
        sample_frames: ``(n, D)`` the first training frames, for TensorBoard (a copy).
        frames_collected: the training frames.
        fit_seconds: the fit's wall time.
    """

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


def stack_outputs(stack: nn.Module, x: Tensor, starts: Tensor | None = None) -> Tensor:
    """The stack's outputs (eval mode); a stack with temporal layers gets the episode
    starts (`torch_sfa.fitting.run_layers`), as in `torch_sfa.fit` and the rollouts."""
    from torch_sfa.fitting import leaves, run_layers
    from torch_sfa.layers.temporal import takes_starts

    with torch.no_grad():
        stack.eval()
        layers = leaves(stack)
        if starts is None or not takes_starts(layers):
            return stack(x)
        return run_layers(layers, x, starts)[0]


def fit_stack(stack: nn.Module, data: Data | WalkStream, *, progress: bool = False) -> float:
    """Fit ``stack`` layer by layer on ``data.inputs`` with ``torch_sfa.fit`` (a
    ``WalkStream``: streamed, one pass per fittable layer); return the seconds. The progress
    bar counts fitted layers.

    Args:
        stack: the feature pipeline (an nn.Sequential of torch_sfa layers).
        data: `Data` (in memory, with its episode starts) or a ``WalkStream``.
        progress: show a tqdm bar.

    Returns:
        The wall time of the fit in seconds.
    """
    from torch_sfa import fit, is_fittable
    from torch_sfa.fitting import leaves

    t0 = time.perf_counter()
    total = sum(is_fittable(m) for m in leaves(stack))
    with tqdm(total=total, desc="fit", unit="layer", disable=not progress) as bar:

        def done(i: int, m: nn.Module) -> None:
            bar.update(1)
            bar.set_postfix(layer=f"{i}:{type(m).__name__}")

        if isinstance(data, Data):
            fit(stack, data.inputs, episode_starts=data.starts, on_layer=done)
        else:
            fit(stack, data.fit_chunks, on_layer=done)
    return time.perf_counter() - t0


@dataclass
class Measured:
    """What both SFA-phase paths measure before the k policy features are chosen, and how
    they get the rest: ``standardize(index)`` -> (mean, std) of those outputs on the
    training data, ``correlate()`` -> (best output, its r) per driving-force component on
    the fresh data."""

    eta_pixels: Tensor
    eta_inputs: Tensor
    input_nonconst: Tensor
    eta_driving_force: Tensor
    eta_features: Tensor
    feature_nonconst: Tensor
    sample_frames: Tensor
    frames_collected: int
    device: torch.device  # where the outputs (and the policy features' buffers) live
    standardize: Callable[[Tensor], tuple[Tensor, Tensor]]
    correlate: Callable[[], tuple[Tensor, Tensor]]


def fit_policy_features(
    stack: nn.Module,
    train: Data | Callable[[], Any],
    fresh: Data | Callable[[], Any],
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
    and each driving-force component's best-correlated output on ``fresh``. ``train`` and
    ``fresh`` are ``Data``, or streams of ``WalkChunk`` (``_measure_stream``).

    Args:
        stack: the fitted pipeline.
        train: the training data (or stream): eta and the standardization.
        fresh: held-out data (or stream): the correlations.
        names: the driving-force names, in column order.
        k: the policy's features: an int, ``"auto"`` (those slower than the slowest
            non-constant input) or ``"all"``.
        select_by: ``"slowest"`` (the k smallest eta) or ``"first"`` (the first k outputs).
        standardize: give the policy zero-mean, unit-variance features.
        rl_noise_std: Gaussian noise on the standardized features during RL.
        sample_frames: training frames kept for TensorBoard.
        fit_seconds: the fit's wall time, recorded in the analysis.

    Returns:
        ``(features, analysis)``: the ``PolicyFeatures`` module the RL phase reads (the
        stack, the chosen columns, their standardization) and the `SfaAnalysis`.

    Raises:
        torch_sfa.errors.ConfigError: every input is constant (key ``task``).
    """
    measure = _measure_data if isinstance(train, Data) else _measure_stream
    m = measure(stack, train, fresh, standardize, sample_frames)  # type: ignore[arg-type]
    if not bool(m.input_nonconst.any()):
        raise ConfigError("task", names, "gives constant inputs: nothing to learn from")
    eta_input_min = float(m.eta_inputs[m.input_nonconst].min())
    chosen = choose_k(k, m.eta_features, m.feature_nonconst, eta_input_min)
    index = select(m.eta_features, m.feature_nonconst, chosen, select_by)
    mean, std = m.standardize(index.to(m.device))
    features = PolicyFeatures(stack, index.to(m.device), mean, std, noise_std=rl_noise_std)

    best_idx, best_corr = m.correlate()
    correlation = {
        name: {"feature": int(i), "corr": float(r)}
        for name, i, r in zip(names, best_idx.tolist(), best_corr.tolist(), strict=True)
    }
    eta_df = m.eta_driving_force.tolist()
    analysis = SfaAnalysis(
        eta_pixels=m.eta_pixels,
        eta_inputs=m.eta_inputs,
        input_nonconst=m.input_nonconst,
        eta_input_min=eta_input_min,
        eta_features=m.eta_features,
        eta_driving_force={n: float(e) for n, e in zip(names, eta_df, strict=True)},
        num_features=int(m.eta_features.numel()),
        k=chosen,
        selected=index.tolist(),
        correlation=correlation,
        sample_frames=m.sample_frames,
        frames_collected=m.frames_collected,
        fit_seconds=float(fit_seconds),
    )
    return features, analysis


def _measure_data(
    stack: nn.Module, train: Data, fresh: Data, standardize: bool, sample_frames: int
) -> Measured:
    """``Measured`` of data in memory: ``eta_of`` each tensor, ``standardization`` of the
    chosen outputs, ``best_correlations`` on the fresh outputs."""
    from torch_sfa.analysis import best_correlations

    eta_pixels, _ = eta_of(train.frames, train.starts)
    eta_inputs, input_nonconst = eta_of(train.inputs, train.starts)
    eta_df, _ = eta_of(train.driving_force, train.starts)
    y = stack_outputs(stack, train.inputs, train.starts)
    eta_features, feat_nonconst = eta_of(y, train.starts)
    return Measured(
        eta_pixels=eta_pixels,
        eta_inputs=eta_inputs,
        input_nonconst=input_nonconst,
        eta_driving_force=eta_df,
        eta_features=eta_features,
        feature_nonconst=feat_nonconst,
        sample_frames=train.frames[0, :sample_frames].cpu().clone(),
        frames_collected=int(train.frames.shape[0] * train.frames.shape[1]),
        device=y.device,
        standardize=lambda index: standardization(y.index_select(-1, index), standardize),
        correlate=lambda: best_correlations(
            stack_outputs(stack, fresh.inputs, fresh.starts), fresh.driving_force
        ),
    )


def _measure_stream(
    stack: nn.Module,
    train: Callable[[], Any],
    fresh: Callable[[], Any],
    standardize: bool,
    sample_frames: int,
) -> Measured:
    """``Measured`` of streams of ``WalkChunk`` (``train()`` and ``fresh()`` each give a
    fresh iterable; a ``WalkStream`` is one): one pass over ``train`` for every eta and the
    outputs' moments, one over ``fresh`` for the correlations; memory: a chunk and a few
    float64 numbers per column. The in-memory result up to rounding when each sequence is
    one chunk; otherwise eta misses the differences across chunk boundaries
    (``SlownessStats``)."""
    stats, samples = _train_stats(stack, train(), sample_frames)
    out = stats["outputs"]
    assert out.mean is not None  # _train_stats refuses an empty stream
    dtype = samples.dtype
    eta_features, feat_nonconst = eta_of_stats(out, dtype)
    eta_inputs, input_nonconst = eta_of_stats(stats[stats["source"]], dtype)

    def scale(index: Tensor) -> tuple[Tensor, Tensor]:
        if not standardize:
            return unit_scaling(index.numel(), dtype, index.device)
        return scaling(out.mean[index], out.std[index], dtype)

    return Measured(
        eta_pixels=eta_of_stats(stats["frames"], dtype)[0],
        eta_inputs=eta_inputs,
        input_nonconst=input_nonconst,
        eta_driving_force=eta_of_stats(stats["driving_force"], dtype)[0],
        eta_features=eta_features,
        feature_nonconst=feat_nonconst,
        sample_frames=samples.cpu(),
        frames_collected=stats["frames"].frames,
        device=out.mean.device,
        standardize=scale,
        correlate=lambda: _stream_correlations(stack, fresh(), dtype),
    )


def _train_stats(
    stack: nn.Module, chunks: Any, sample_frames: int
) -> tuple[dict[str, Any], Tensor]:
    """One pass over the training chunks: ``SlownessStats`` of the frames, the driving
    force and the stack's outputs (the inputs are the frames or the driving force: their
    stats are under ``stats[stats["source"]]``), and the first ``sample_frames`` frames of
    the first sequence."""
    stats: dict[str, Any] = {n: SlownessStats() for n in ("frames", "driving_force", "outputs")}
    samples: list[Tensor] = []
    c: WalkChunk | None = None
    for c in chunks:
        y = stack_outputs(stack, c.inputs, c.starts)
        for name, x in (("frames", c.frames), ("driving_force", c.driving_force), ("outputs", y)):
            stats[name].add(x, c.starts, continued=c.continued)
        if c.group == 0 and (c.t0 == 0 or c.t0 < sample_frames):
            samples.append(c.frames[0, : max(0, sample_frames - c.t0)].clone())
    if c is None:
        raise ValueError("fit_policy_features: the training stream yielded no chunks")
    stats["source"] = c.source
    return stats, torch.cat(samples)


def _stream_correlations(
    stack: nn.Module, chunks: Any, dtype: torch.dtype
) -> tuple[Tensor, Tensor]:
    """``best_correlations`` of the stack's outputs with the driving force over a stream
    (r rounded to the outputs' dtype first, as ``correlation`` returns it)."""
    stats = CorrelationStats()
    for c in chunks:
        stats.add(stack_outputs(stack, c.inputs, c.starts), c.driving_force)
    return best_of(stats.correlation().to(dtype))


def _walk_settings(exp: Any, tag: str, frames: int | None) -> dict[str, Any]:
    """The walk keywords of an ``Experiment`` shared by ``collect_walk_data`` and
    ``WalkStream``: ``collect.frames`` for tag "collect" (the training set),
    ``analysis.frames`` for tag "analysis" (the fresh set), unless ``frames`` is given."""
    if frames is None:
        frames = exp.collect.frames if tag == "collect" else exp.analysis.frames
    return {
        "frames": frames,
        "envs": exp.collect.envs,
        "seed": exp.seed,
        "device": exp.device,
        "source": exp.features.source,
        "tag": tag,
        "stepping": exp.stepping,
    }


def experiment_walk_data(
    exp: Any, tag: str = "collect", frames: int | None = None, progress: bool = False
) -> Data:
    """An ``Experiment``'s random-walk data: ``collect.frames`` for tag "collect" (the
    training set), ``analysis.frames`` for tag "analysis" (the fresh set), unless ``frames``
    is given; seeded, sourced and stepped as in a run."""
    return collect_walk_data(exp.task, **_walk_settings(exp, tag, frames), progress=progress)


def experiment_walk_stream(exp: Any, tag: str = "collect", frames: int | None = None) -> WalkStream:
    """An ``Experiment``'s random walk as a ``WalkStream``: the walk of
    ``experiment_walk_data`` in chunks of at most ``collect.chunk_mb`` MiB of frames."""
    return WalkStream(exp.task, **_walk_settings(exp, tag, frames), chunk_mb=exp.collect.chunk_mb)


def experiment_streams(exp: Any) -> bool:
    """Whether ``exp``'s SFA phase streams its walk (``collect.stream``; ``auto``: when the
    training and analysis frames and driving force in float32 exceed 2 GiB)."""
    task = exp.task
    dim, forces = math.prod(task.frame_shape), len(task.driving_force_names)
    nbytes = walk_bytes(dim, forces, exp.collect.frames + exp.analysis.frames)
    return should_stream(exp.collect.stream, nbytes)


def experiment_policy_features(
    exp: Any,
    stack: nn.Module,
    train: Data | WalkStream,
    fresh: Data | WalkStream,
    fit_seconds: float = 0.0,
) -> tuple[PolicyFeatures, SfaAnalysis]:
    """``fit_policy_features`` (of ``Data`` or ``WalkStream``s) with an ``Experiment``'s
    feature and logging settings."""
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
    """The whole SFA phase of an ``Experiment``: collect (or stream), fit, analyse.

    Returns:
        ``(features, analysis)`` as `fit_policy_features`.
    """
    progress = exp.logging.progress
    if experiment_streams(exp):
        walk: Callable[[Any, str], Data | WalkStream] = experiment_walk_stream
    else:
        walk = functools.partial(experiment_walk_data, progress=progress)
    train = walk(exp, "collect")
    stack = make_stack(exp).to(exp.device)
    fit_seconds = fit_stack(stack, train, progress=progress)
    fresh = walk(exp, "analysis")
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

"""From the composed config to typed objects: the only code past ``train.py`` that reads it.

``build(cfg) -> Experiment`` refuses unknown keys, builds every object the run needs (env
params, walk, feature stack, optimizer) once as a probe, and checks the few cross-field
rules, all before any long work: a bad value fails in about a second with a ``ConfigError``
naming its dotted key. Constructors raise ``ArgumentError`` carrying the argument's name,
which becomes the key (``optimizer.std``); no message text is parsed.

The stack and the optimizer have a ``_target_`` and are built with ``hydra.utils.instantiate``
(as partials: the stack takes its derived seed, the optimizer its center). The env params and
the walk have none: ``task.name`` picks the params type from the task registry, so a task
config stays flat (``task.image_size=20``) and ``null`` keeps the params default; they are
built by calling that type, the thin equivalent of ``instantiate`` for a flat node.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torch import Tensor, nn

from torch_sfa.errors import ArgumentError, ConfigError
from torch_sfa.experiment import jobenv
from torch_sfa.experiment.schema import TASK_KEYS, WALK_EXCLUDED, Config, FeaturesConfig
from torch_sfa.experiment.spec import Drift, Experiment, Features, OptimizerFactory, Task, Walk
from torch_sfa.seeding import derive_seed


# ------------------------------------------------------------------------- checks
def check_keys(node: Any, schema: type | None = None, prefix: str = "") -> None:
    """Refuse keys a structured node's dataclass does not declare (``+rl.episode=5``)."""
    if not isinstance(node, DictConfig):
        return
    schema = OmegaConf.get_type(node) if schema is None else schema
    if dataclasses.is_dataclass(schema):
        known = {f.name for f in dataclasses.fields(schema)}
        for key in node.keys():
            if key not in known:
                raise ConfigError(
                    f"{prefix}{key}",
                    OmegaConf.select(node, str(key), throw_on_resolution_failure=False),
                    f"is not a setting of {prefix.rstrip('.') or 'the config'} "
                    f"({', '.join(sorted(known))})",
                )
    for key in node.keys():
        check_keys(node._get_node(key), None, f"{prefix}{key}.")


def _to_object(node: Any, key: str) -> Any:
    """A settings dataclass from its node; its ``__post_init__`` ranges become ConfigErrors."""
    try:
        return OmegaConf.to_object(node)
    except ArgumentError as err:
        raise ConfigError(f"{key}.{err.name}", err.value, err.why) from err


def _plain(node: Any) -> dict[str, Any]:
    """A config node as a dict without its null values (null = the callee's default)."""
    out = OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node
    return {k: v for k, v in dict(out or {}).items() if v is not None}


def resolve_device(value: Any) -> torch.device:
    """``auto`` -> CUDA when present, else CPU; asking for CUDA where there is none fails."""
    why = "must be auto, cpu, cuda or cuda:N"
    if not isinstance(value, str):
        raise ConfigError("device", value, why)
    if value == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(value)
    except RuntimeError as err:
        raise ConfigError("device", value, why) from err
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError("device", value, "CUDA was asked for but torch sees no CUDA device")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ConfigError(
                "device", value, f"only {torch.cuda.device_count()} CUDA device(s) present"
            )
    elif device.type != "cpu":
        raise ConfigError("device", value, why)
    return device


def resolve_threads(value: Any, parallel_jobs: int) -> int:
    """Torch CPU threads for this job: ``auto`` shares the cores among parallel jobs."""
    if value == "auto":
        return max(1, jobenv.usable_cores() // max(1, parallel_jobs))
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError("threads", value, "must be auto or an integer >= 1")
    return value


def _resume(value: Any) -> bool | Path:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip():
        low = value.lower()
        return low == "true" if low in ("true", "false") else Path(value).expanduser()
    raise ConfigError("resume", value, "must be true, false or a checkpoint path")


# ---------------------------------------------------------------------- builders
def build_task(node: DictConfig) -> Task:
    """The task's env params and walk, built (so their constructors check every value)."""
    from torch_sfa.envs import AimedWalk, BalancingWalk, RandomWalk
    from torch_sfa.envs.registry import TASKS

    name = node.name
    if name not in TASKS:
        raise ConfigError("task.name", name, f"must be one of {', '.join(sorted(TASKS))}")
    fields = {k: v for k, v in _plain(node).items() if k not in TASK_KEYS}
    try:
        params = TASKS[name].params_type(**fields)
    except ArgumentError as err:
        raise ConfigError(f"task.{err.name}", err.value, err.why) from err
    missing = getattr(TASKS[name], "missing", None)  # a GymTask's optional extra
    why = missing() if missing is not None else None
    if why is not None:
        raise ConfigError("task.name", name, why)
    settings = {k: float(v) if isinstance(v, int) else v for k, v in _plain(node.walk).items()}
    aim_keys = set(inspect.signature(AimedWalk).parameters) - set(WALK_EXCLUDED)
    aimed = {k: v for k, v in settings.items() if k in aim_keys}
    own = {"pong": AimedWalk, "cartpole": BalancingWalk}  # the torch tasks' aimed walks
    aimer = own[name] if name in own else getattr(TASKS[name], "aimed_walk", None)
    if aimed.get("aim_prob") and aimer is None:
        raise ConfigError(
            "task.walk.aim_prob",
            aimed["aim_prob"],
            f"must be 0 or null: task {name} has no aimed walk (Pong, ALE Pong and "
            "cart-pole have one)",
        )
    walk = Walk({k: v for k, v in settings.items() if k not in aim_keys}, aimed, aimer)
    try:
        RandomWalk(**walk.random_walk)
        if aimed and aimer is not None:
            aimer(RandomWalk(), **aimed)
    except ArgumentError as err:
        raise ConfigError(f"task.walk.{err.name}", err.value, err.why) from err
    drift = build_drift(name, params, node.get("drift"))
    return Task(name, params, bool(node.time_frame), walk, drift)


def build_drift(name: str, params: Any, node: DictConfig | None) -> Drift | None:
    """``task.drift``: None when ``at_episode`` is null; the changed params otherwise (built,
    so the params constructor checks them). Only tasks simulated in torch (a `Dynamics`)
    can change their params mid-run."""
    from torch_sfa.envs.dynamics import Dynamics
    from torch_sfa.envs.registry import TASKS

    spec = {} if node is None else {k: v for k, v in _plain(node).items() if v is not None}
    at = spec.pop("at_episode", None)
    if at is None:
        if spec:
            first = next(iter(spec))
            raise ConfigError(f"task.drift.{first}", spec[first], "needs task.drift.at_episode")
        return None
    if isinstance(at, bool) or not isinstance(at, int) or at < 0:
        raise ConfigError("task.drift.at_episode", at, "must be null or an integer >= 0")
    if not spec:
        raise ConfigError("task.drift.at_episode", at, "needs at least one changed task field")
    if not isinstance(TASKS[name], Dynamics):
        why = "must be a task simulated in torch (pong, pong_hard, cartpole) to drift"
        raise ConfigError("task.name", name, why)
    try:
        after = dataclasses.replace(params, **spec)
    except ArgumentError as err:
        raise ConfigError(f"task.drift.{err.name}", err.value, err.why) from err
    return Drift(at, after)


def _instantiate_error(key: str, err: Exception) -> ConfigError:
    """The ConfigError of a failed ``instantiate``: the argument's key when a constructor
    raised ``ArgumentError``, the ``_target_`` when the import failed."""
    cause = err.__cause__ if isinstance(err, InstantiationException) else err
    if isinstance(cause, ArgumentError):
        return ConfigError(f"{key}.{cause.name}", cause.value, f"{cause.owner}: {cause.why}")
    return ConfigError(key, None, str(err))


def build_features(
    node: DictConfig,
    seed: int,
    frame_shape: tuple[int, ...] | None = None,
    driving_force_names: tuple[str, ...] = (),
) -> Features:
    """Feature settings and the stack factory; the stack is built once as a probe. A factory
    taking ``image_shape`` (`hsfa_stack`) gets the task's ``frame_shape`` unless the config
    sets it (a time frame's (2, H, W) with ``channels_first``). ``features.components`` are
    looked up in the task's ``driving_force_names``."""
    settings: FeaturesConfig = _to_object_features(node)
    columns = _component_columns(settings, driving_force_names)
    stack = None
    if node.stack is not None:
        spec = _plain(node.stack)
        if not isinstance(spec.get("_target_"), str):
            raise ConfigError("features.stack._target_", spec.get("_target_"), "must be set")
        try:
            factory = instantiate(spec, _partial_=True)
        except InstantiationException as err:
            raise ConfigError("features.stack._target_", spec["_target_"], str(err)) from err

        arguments = inspect.signature(factory.func).parameters
        takes_seed = "seed" in arguments
        if "image_shape" in arguments and "image_shape" not in spec:
            factory = _with_image_shape(factory, settings.source.value, frame_shape)

        def stack(s: int, factory: Any = factory) -> nn.Module:
            return factory(seed=s) if takes_seed else factory()

        try:
            probe = stack(derive_seed(seed, "stack"))
        except (ArgumentError, TypeError, ValueError) as err:
            raise _instantiate_error("features.stack", err) from err
        out = spec.get("out_features")
        if isinstance(settings.k, int) and isinstance(out, int) and settings.k > out:
            raise ConfigError(
                "features.k",
                settings.k,
                f"is larger than the {out} features fitted (features.stack.out_features={out})",
            )
        del probe
    if columns is not None:
        stack = _with_head(stack, columns)
    k, select = settings.k, settings.select.value
    if settings.deltas and settings.velocities:
        why = "and features.deltas are two kinds of policy input: set one of them"
        raise ConfigError("features.velocities", settings.velocities, why)
    if settings.deltas:
        stack = _with_deltas(stack, k)
        k, select = "all", "first"
    lags = _velocity_lags(settings)
    if settings.velocities:
        stack = _with_velocities(stack, k, settings.velocities, lags)
        k, select = "all", "first"
    return Features(
        name=settings.name,
        source=settings.source.value,
        k=k,
        select=select,
        standardize=settings.standardize,
        rl_noise_std=float(settings.rl_noise_std),
        stack=stack,
        deltas=settings.deltas,
    )


def _component_columns(settings: FeaturesConfig, names: tuple[str, ...]) -> list[int] | None:
    """The indices of ``features.components`` in the task's driving force (None: all)."""
    chosen = settings.components
    if chosen is None:
        return None
    if settings.source.value != "driving_force":
        why = "names driving-force components: needs features.source=driving_force"
        raise ConfigError("features.components", chosen, why)
    if not chosen or len(set(chosen)) != len(chosen):
        raise ConfigError("features.components", chosen, "must be distinct names, at least one")
    unknown = [c for c in chosen if c not in names]
    if unknown:
        why = f"has {unknown}, not in this task's driving force {list(names)}"
        raise ConfigError("features.components", chosen, why)
    return [names.index(c) for c in chosen]


def _with_head(stack: Callable[[int], nn.Module] | None, columns: list[int]) -> Any:
    """``features.components``: `Columns` of the driving force, then the stack (if any)."""
    from torch_sfa.layers import Columns

    def with_head(s: int) -> nn.Module:
        return nn.Sequential(Columns(columns), *([] if stack is None else [stack(s)]))

    return with_head


def _with_deltas(stack: Callable[[int], nn.Module] | None, k: int | str) -> Any:
    """``features.deltas``: the stack, then its first k outputs (an SFA stack's k slowest,
    the driving force's first k), then `Difference`: the policy sees y_t and y_t - y_(t-1)
    (0 at an episode's first step), standardized like any output."""
    from torch_sfa.layers import Difference
    from torch_sfa.layers.temporal import FirstFeatures

    _require_chosen_k("features.deltas", True, k)

    def tail() -> list[nn.Module]:
        return [*([FirstFeatures(k)] if isinstance(k, int) else []), Difference("both")]

    return _with_tail(stack, tail)


def _velocity_lags(settings: FeaturesConfig) -> tuple[int, ...]:
    """``features.velocity_lags``, checked: distinct ints >= 2, and only with velocities."""
    from torch_sfa.layers.arguments import check_lags

    lags = list(settings.velocity_lags)
    if lags and not settings.velocities:
        why = "chooses the basis of features.velocities: set features.velocities too"
        raise ConfigError("features.velocity_lags", lags, why)
    try:
        return check_lags("DifferenceSFA", lags)
    except ArgumentError as err:
        raise ConfigError("features.velocity_lags", lags, err.why) from err


def _with_velocities(
    stack: Callable[[int], nn.Module] | None, k: int | str, n: int, lags: tuple[int, ...]
) -> Any:
    """``features.velocities``: the stack, then `DifferenceSFA(n, keep=k, lags=lags)`: the
    policy sees the stack's first k outputs (an SFA stack's k slowest, the driving force's
    first k; all for k = all) and the n slowest linear features of the time differences of
    all its outputs, standardized like any output."""
    from torch_sfa.layers import DifferenceSFA

    _require_chosen_k("features.velocities", n, k)
    keep = k if isinstance(k, int) else None
    return _with_tail(stack, lambda: [DifferenceSFA(n, keep=keep, lags=lags)])


def _require_chosen_k(key: str, value: Any, k: int | str) -> None:
    """A temporal policy input (``key``) reads the stack's first k columns, so k must be
    known before the analysis: an integer or all, not auto."""
    if k == "auto":
        why = "needs features.k an integer or all: the k columns are chosen before the analysis"
        raise ConfigError(key, value, why)


def _with_tail(
    stack: Callable[[int], nn.Module] | None, tail: Callable[[], list[nn.Module]]
) -> Any:
    """The stack factory followed by fresh ``tail()`` layers (no stack: the tail alone)."""

    def with_tail(s: int) -> nn.Module:
        return nn.Sequential(*([] if stack is None else [stack(s)]), *tail())

    return with_tail


def _with_image_shape(factory: Any, source: str, frame_shape: tuple[int, ...] | None) -> Any:
    """``factory`` with the task's frame shape as ``image_shape`` (receptive fields cut
    frames, so the stack must read them)."""
    if source != "frames" or frame_shape is None:
        why = "must be frames: this features.stack cuts the frames into receptive fields"
        raise ConfigError("features.source", source, why)
    extra: dict[str, Any] = {"image_shape": tuple(frame_shape)}
    if len(frame_shape) == 3:  # (2, H, W): the time frame, channels first
        extra["channels_first"] = True
    return functools.partial(factory, **extra)


def _to_object_features(node: DictConfig) -> FeaturesConfig:
    """FeaturesConfig without its stack node (built separately, it has its own schema)."""
    plain = OmegaConf.to_container(node, resolve=True)
    assert isinstance(plain, dict)
    plain["stack"] = None
    try:
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(FeaturesConfig), plain))
    except ArgumentError as err:
        raise ConfigError(f"features.{err.name}", err.value, err.why) from err


def build_optimizer(node: DictConfig, runs: int, seed: int) -> tuple[OptimizerFactory, str]:
    """``factory(center, seed)`` of the policy search; probed on a (runs, 2) center."""
    spec = _plain(node)
    target = spec.get("_target_")
    if not isinstance(target, str):
        raise ConfigError("optimizer._target_", target, "must be set (see conf/optimizer)")
    try:
        partial = instantiate(spec, _partial_=True)
    except InstantiationException as err:
        raise ConfigError("optimizer._target_", target, str(err)) from err

    def factory(center: Tensor, s: int) -> Any:
        return partial(center, seed=s)

    try:
        factory(torch.zeros(runs, 2), derive_seed(seed, "opt"))
    except (ArgumentError, TypeError, ValueError) as err:
        raise _instantiate_error("optimizer", err) from err
    return factory, target.rsplit(".", 1)[-1]


def _hparams(cfg: DictConfig, task: Task, features: Features, optimizer: str) -> dict[str, Any]:
    """The values a sweep compares: the main knobs plus every key set on the command line."""
    keys = ["seed", "features.k", "rl.runs", "rl.episodes", "rl.popsize", "rl.episodes_per_sample"]
    keys += ["rl.common_starts", "task.time_frame"]
    keys += ["task.image_size", "task.paddle_speed"] if task.name == "pong" else []
    keys += ["task.width", "task.height"] if task.name == "cartpole" else []
    out: dict[str, Any] = {"task": task.name, "features": features.name, "optimizer": optimizer}
    for key in keys + jobenv.swept_keys():
        if key in ("task", "features", "optimizer", "experiment", "sweep"):
            continue
        value = OmegaConf.select(cfg, key)
        if value is not None and not OmegaConf.is_config(value):
            out[key] = value.value if hasattr(value, "value") else value
    return out


def build(cfg: DictConfig) -> Experiment:
    """Check ``cfg`` and turn it into an ``Experiment`` (see the module docstring).

    Every object is built once here as a probe (env params, walk, stack, optimizer), so a
    bad value fails before any work, naming its key.

    Args:
        cfg: the composed config (``conf/config.yaml`` plus overrides).

    Returns:
        The `Experiment`: typed objects and plain values; nothing past it reads ``cfg``.

    Raises:
        torch_sfa.errors.ConfigError: a missing group, an unknown key, or a value out of
            range, with the dotted key (``task.drift.camera_x``, ``features.stack.window``).
    """
    for key in ("task", "features", "optimizer"):
        if OmegaConf.select(cfg, key) is None:
            raise ConfigError(key, None, "is missing from the config")
    check_keys(cfg, Config)
    seed = cfg.seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("seed", seed, "must be an integer >= 0")
    step = cfg.step_threads
    if step is not None and step < 1:
        raise ConfigError("step_threads", step, "must be null or an integer >= 1")
    collect = _to_object(cfg.collect, "collect")
    analysis = _to_object(cfg.analysis, "analysis")
    if analysis.frames // collect.envs < 2:
        raise ConfigError(
            "analysis.frames",
            analysis.frames,
            f"gives fewer than 2 frames per environment (collect.envs={collect.envs})",
        )
    rl = _to_object(cfg.rl, "rl")
    online = _to_object(cfg.online, "online")
    logging_cfg = _to_object(cfg.logging, "logging")
    task = build_task(cfg.task)
    features = build_features(cfg.features, seed, task.frame_shape, task.driving_force_names)
    optimizer, optimizer_name = build_optimizer(cfg.optimizer, rl.runs, seed)
    k = cfg.features.k  # before features.deltas made it all
    if cfg.features.stack is None and isinstance(k, int):
        components = cfg.features.components
        width = (
            math.prod(task.frame_shape)
            if features.source == "frames"
            else len(components or task.driving_force_names)
        )
        if k > width:
            raise ConfigError(
                "features.k", k, f"is larger than the {width} inputs ({features.source})"
            )
    if rl.max_steps is None and not isinstance(getattr(task.params, "max_steps", None), int):
        why = f"must be set: the {task.name} params have no max_steps to cap the rollouts"
        raise ConfigError("rl.max_steps", None, why)
    threads = resolve_threads(cfg.threads, jobenv.parallel_jobs())
    config = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    assert isinstance(config, dict)
    return Experiment(
        seed=seed,
        device=resolve_device(cfg.device),
        threads=threads,
        step_threads=step,
        resume=_resume(cfg.resume),
        task=task,
        features=features,
        optimizer=optimizer,
        optimizer_name=optimizer_name,
        collect=collect,
        analysis=analysis,
        rl=rl,
        logging=logging_cfg,
        output_dir=jobenv.output_dir(cfg.paths.output_dir),
        outputs_root=jobenv.outputs_root(cfg.paths.outputs),
        config=config,
        hparams=_hparams(cfg, task, features, optimizer_name),
        online=online,
    )

"""The typed config schema: one dataclass per config group, registered in Hydra's ConfigStore.

OmegaConf checks types and enums against these dataclasses while Hydra composes the config,
so ``rl.runs=abc`` or ``features.source=pixels`` fails at once naming the dotted key.
``check_keys`` refuses keys the schema does not know (``+rl.episode=5``: Hydra adds such a
key to a structured node without complaint). Value ranges stay with the code that owns
them: the env params dataclasses, the walks, the layers, the optimizers, and the
``__post_init__`` of the settings dataclasses below, which are the typed objects the phases
get (``OmegaConf.to_object`` builds them; see ``build.py``).

Task schemas are generated from the task's params dataclass (every params field, optional,
null = the params default), so a new task needs no second list of its keys. Stack schemas
are generated from the factory's signature (like hydra-zen's ``builds``).

The YAML files under ``conf/`` name their schema first in their defaults list
(``task/pong.yaml``: ``defaults: [pong_schema, _self_]``).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import types
import typing
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Optional

from hydra.core.config_store import ConfigStore

from torch_sfa.errors import ArgumentError


def _check_int(owner: str, name: str, value: Any, low: int, optional: bool = False) -> None:
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ArgumentError(owner, name, value, f"must be an integer >= {low}")


def _check_number(owner: str, name: str, value: Any, *, zero: bool = True) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not zero):
        why = "must be a finite number " + (">= 0" if zero else "> 0")
        raise ArgumentError(owner, name, value, why)


# ------------------------------------------------------------------------------ task
def _keyword_fields(fn: Any, exclude: tuple[str, ...]) -> list[tuple[str, Any, Any]]:
    """``(name, Optional[type], default None)`` for each keyword argument of ``fn``: a schema
    field per argument, null meaning the argument's own default."""
    hints = typing.get_type_hints(fn)
    fields = []
    for p in inspect.signature(fn).parameters.values():
        if p.name in exclude or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        hint = hints.get(p.name, Any)
        if typing.get_origin(hint) in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(hint) if a is not type(None)]
            hint = args[0] if len(args) == 1 and args[0] in (int, float, bool, str) else Any
        elif typing.get_origin(hint) is not None:  # Sequence[int] etc.: the callee checks it
            hint = Any
        kind = Any if hint is Any else Optional[hint]  # noqa: UP045 (a runtime type)
        fields.append((p.name, kind, field(default=None)))
    return fields


#: walk arguments that are the walk itself or its seed, not settings
WALK_EXCLUDED = ("self", "walk", "seed")


def walk_schema() -> type:
    """The SFA phase's walk: ``RandomWalk``'s settings, and ``AimedWalk``'s (Pong: a share of
    aimed approaches), generated from their signatures; null = their defaults."""
    from torch_sfa.envs import AimedWalk, RandomWalk

    fields = _keyword_fields(RandomWalk.__init__, WALK_EXCLUDED)
    fields += _keyword_fields(AimedWalk.__init__, WALK_EXCLUDED)
    doc = "Walk settings: RandomWalk's and AimedWalk's keyword arguments (null = default)."
    return dataclasses.make_dataclass(
        "WalkConfig", fields, namespace={"__doc__": doc, "__module__": __name__}
    )


#: task keys that are not params fields of the environment
TASK_KEYS = ("name", "time_frame", "walk", "drift")


def drift_schema(params_type: type) -> type:
    """A drifting task: from RL episode ``at_episode`` on, the params fields set here (null =
    unchanged) replace the task's; generated from the params type."""
    hints = typing.get_type_hints(params_type)
    fields: list[tuple[str, Any, Any]] = [("at_episode", Optional[int], field(default=None))]  # noqa: UP045
    for f in dataclasses.fields(params_type):
        fields.append((f.name, _optional(hints[f.name]), field(default=None)))
    doc = "The world's change: at_episode and the params fields it changes (null = unchanged)."
    return dataclasses.make_dataclass(
        f"{params_type.__name__.removesuffix('Params')}DriftConfig",
        fields,
        namespace={"__doc__": doc, "__module__": __name__},
    )


def _optional(hint: Any) -> Any:
    """``int`` / ``int | None`` -> ``Optional[int]`` (OmegaConf wants typing's Optional)."""
    args = typing.get_args(hint)
    if args and type(None) in args:
        (hint,) = [a for a in args if a is not type(None)]
    return Optional[hint]  # noqa: UP045 (a runtime type for make_dataclass)


def task_schema(name: str, params_type: type) -> type:
    """The schema of task ``name``: every field of ``params_type`` (null = its default),
    plus ``name``, ``time_frame``, ``walk`` and ``drift``."""
    hints = typing.get_type_hints(params_type)
    fields: list[tuple[str, Any, Any]] = [("name", str, field(default=name))]
    fields += [("time_frame", bool, field(default=False))]
    walk = walk_schema()
    fields += [("walk", walk, field(default_factory=walk))]
    drift = drift_schema(params_type)
    fields += [("drift", drift, field(default_factory=drift))]
    for f in dataclasses.fields(params_type):
        fields.append((f.name, _optional(hints[f.name]), field(default=None)))
    doc = f"Task ``{name}``: {params_type.__name__} fields (null = default), time frame, walk."
    return dataclasses.make_dataclass(
        f"{params_type.__name__.removesuffix('Params')}TaskConfig",
        fields,
        namespace={"__doc__": doc, "__module__": __name__},
    )


# -------------------------------------------------------------------------- features
class Source(str, Enum):
    """What the feature pipeline reads."""

    frames = "frames"
    driving_force = "driving_force"


class Select(str, Enum):
    """Which k outputs the policy gets."""

    slowest = "slowest"  # the k with the smallest eta
    first = "first"  # the first k outputs


@dataclass
class FeaturesConfig:
    """The policy features: a fitted stack (or none), then k standardized outputs.

    ``k``: an integer >= 1, ``auto`` (outputs slower than the slowest non-constant input,
    thesis section 4.1) or ``all`` (OmegaConf has no unions: checked in ``__post_init__``).
    ``stack``: null, or a stack schema with ``_target_`` (built with the derived seed).
    ``deltas``: the policy sees the k features and their time differences (2k inputs;
    ``build`` appends `FirstFeatures(k)` and `Difference` to the stack).
    ``velocities``: the policy sees the k features and the ``velocities`` slowest linear
    features of the time differences of all the stack's outputs (k + velocities inputs;
    ``build`` appends `DifferenceSFA(velocities, keep=k)`); 0: none.
    ``velocity_lags``: the time lags (ints >= 2) whose covariances choose the basis of those
    difference features (`DifferenceSFA`'s ``lags``: directions that flip equally often come
    out as any rotation of each other without them); empty: SFA's own basis.
    """

    name: str = "custom"
    source: Source = Source.frames
    k: Any = 8
    select: Select = Select.slowest
    standardize: bool = True
    rl_noise_std: float = 0.0
    deltas: bool = False
    velocities: int = 0
    velocity_lags: list[int] = field(default_factory=list)
    components: Optional[list[str]] = None  # noqa: UP045 (OmegaConf wants typing's Optional)
    stack: Any = None

    def __post_init__(self) -> None:
        k = self.k
        integer = isinstance(k, int) and not isinstance(k, bool)
        if not (k in ("auto", "all") or (integer and k >= 1)):
            raise ArgumentError("features", "k", k, "must be an integer >= 1, auto or all")
        _check_number("features", "rl_noise_std", self.rl_noise_std)
        _check_int("features", "velocities", self.velocities, 0)


def builds(factory: Any, *, exclude: tuple[str, ...] = ("seed",)) -> type:
    """A schema of ``factory``'s keyword arguments (null = the factory's default) with its
    ``_target_``: what hydra-zen's ``builds(populate_full_signature=True)`` gives."""
    target = f"{factory.__module__}.{factory.__qualname__}"
    fields = [("_target_", str, field(default=target)), *_keyword_fields(factory, exclude)]
    name = "".join(w.title() for w in factory.__name__.split("_")) + "Config"
    doc = f"Arguments of ``{target}`` (null = its default)."
    return dataclasses.make_dataclass(
        name, fields, namespace={"__doc__": doc, "__module__": __name__}
    )


# ------------------------------------------------------------------------- optimizer
@dataclass
class FEMConfig:
    """``torch_sfa.optim.FEM(center, std, seed=..., **settings)``; null: FEM's default."""

    _target_: str = "torch_sfa.optim.FEM"
    std: float | None = None
    inflation: float | None = None
    min_std: float | None = None
    window: int | None = None
    forget: float | None = None
    cov_forget: float | None = None
    top_fraction: float | None = None
    warmup: int | None = None
    diagonal: bool | None = None
    restart_below: float | None = None
    restart_after: int | None = None


@dataclass
class HillClimberConfig:
    """``torch_sfa.optim.HillClimber(center, std, temperature, seed=...)``."""

    _target_: str = "torch_sfa.optim.HillClimber"
    std: float | None = None
    temperature: float | None = None


# -------------------------------------------------------------------- phase settings
@dataclass
class CollectConfig:
    """SFA-phase data: ``frames`` in total from ``envs`` independent random walks.

    ``stream``: ``auto`` (stream when the training and analysis frames in float32 would
    take more than 2 GiB), ``true`` or ``false`` (OmegaConf has no unions: checked in
    ``__post_init__``). A streamed phase re-runs the walk from its seeds for every pass and
    holds one chunk of at most ``chunk_mb`` MiB of frames (> 0) at a time: environments in
    groups, each group's walk in time blocks (``experiment/walk_stream.py``); a time
    difference across a block boundary is lost (1/S of them for blocks of S steps).
    """

    frames: int = 96000
    envs: int = 64
    stream: Any = "auto"
    chunk_mb: float = 160.0

    def __post_init__(self) -> None:
        _check_int("collect", "envs", self.envs, 1)
        _check_int("collect", "frames", self.frames, 1)
        if self.frames // self.envs < 2:
            raise ArgumentError(
                "collect", "frames", self.frames, f"gives < 2 frames per env (envs={self.envs})"
            )
        self.stream = _stream_setting(self.stream)
        _check_number("collect", "chunk_mb", self.chunk_mb, zero=False)


def _stream_setting(value: Any) -> bool | str:
    """``collect.stream`` as True, False or "auto" (a "true"/"false" string is accepted)."""
    if isinstance(value, str) and value.lower() in ("auto", "true", "false"):
        low = value.lower()
        return low if low == "auto" else low == "true"
    if isinstance(value, bool):
        return value
    raise ArgumentError("collect", "stream", value, "must be auto, true or false")


@dataclass
class AnalysisConfig:
    """The correlation analysis: fresh random-walk data of ``frames`` frames."""

    frames: int = 32000

    def __post_init__(self) -> None:
        _check_int("analysis", "frames", self.frames, 1)


@dataclass
class RlConfig:
    """The RL phase: ``runs`` searches of ``episodes`` episodes; each generation every search
    plays ``popsize`` x ``episodes_per_sample`` episodes (a multiple of ``episodes``)."""

    runs: int = 10
    episodes: int = 500
    popsize: int = 10
    episodes_per_sample: int = 1
    common_starts: bool = False
    bias: bool = True
    max_steps: int | None = None
    checkpoint_every: int = 5
    stop_after_episodes: int | None = None

    def __post_init__(self) -> None:
        for key in ("runs", "episodes", "popsize", "episodes_per_sample", "checkpoint_every"):
            _check_int("rl", key, getattr(self, key), 1)
        _check_int("rl", "max_steps", self.max_steps, 1, optional=True)
        _check_int("rl", "stop_after_episodes", self.stop_after_episodes, 1, optional=True)
        if self.episodes % self.episodes_per_generation:
            raise ArgumentError(
                "rl",
                "episodes",
                self.episodes,
                f"must be a multiple of rl.popsize x rl.episodes_per_sample = "
                f"{self.episodes_per_generation} (each generation plays that many per run)",
            )

    @property
    def episodes_per_generation(self) -> int:
        """Episodes each search plays per generation: ``popsize x episodes_per_sample``."""
        return self.popsize * self.episodes_per_sample

    @property
    def generations(self) -> int:
        return self.episodes // self.episodes_per_generation


@dataclass
class OnlineConfig:
    """Online features in the RL phase: before each generation, ``frames`` frames of the
    SFA-phase walk (``envs`` environments) in the world the agent faces now; the policy
    features' correlation with the driving force is measured on them (before learning:
    prequential), then the stack's OnlineSFA layers learn from them (``schedule``, see
    `torch_sfa.online.update`). 0: off."""

    frames: int = 0
    envs: int = 64
    schedule: str = "swap"

    def __post_init__(self) -> None:
        from torch_sfa.online import SCHEDULES

        if self.schedule not in SCHEDULES:
            listed = ", ".join(SCHEDULES)
            raise ArgumentError("online", "schedule", self.schedule, f"must be one of {listed}")
        _check_int("online", "frames", self.frames, 0)
        _check_int("online", "envs", self.envs, 1)
        if self.frames and self.frames // self.envs < 2:
            raise ArgumentError(
                "online", "frames", self.frames, f"gives < 2 frames per env (envs={self.envs})"
            )

    @property
    def steps(self) -> int:
        """Walk steps per environment and generation."""
        return self.frames // self.envs


@dataclass
class LoggingConfig:
    """TensorBoard frames, terminal progress bars and PNG figures."""

    frames: int = 16
    progress: bool = True
    figures: bool = True

    def __post_init__(self) -> None:
        _check_int("logging", "frames", self.frames, 0)


@dataclass
class PathsConfig:
    outputs: str = "outputs"
    output_dir: str | None = None


@dataclass
class Config:
    """The whole experiment (``conf/config.yaml`` fills it). ``resume``: false, true or a
    path; ``threads``: auto or an int (OmegaConf has no unions: checked in ``build``)."""

    task: Any = None
    features: Any = None
    optimizer: Any = None
    seed: int = 0
    device: str = "auto"
    resume: Any = False
    threads: Any = "auto"
    step_threads: int | None = 1
    collect: CollectConfig = field(default_factory=CollectConfig)
    analysis: AnalysisConfig = field(default_factory=AnalysisConfig)
    rl: RlConfig = field(default_factory=RlConfig)
    online: OnlineConfig = field(default_factory=OnlineConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)


def stack_factories() -> tuple[Any, ...]:
    """The stack factories a ``features`` config can name: each gets a schema
    ``stack/<name>_schema`` (a features YAML puts it at ``stack``). A new feature pipeline is
    one factory here and one ``conf/features/*.yaml``."""
    from torch_sfa import online, stacks, temporal_stacks

    return (
        stacks.sfa_stack,
        stacks.pca_stack,
        stacks.pca_ica_stack,
        stacks.hsfa_stack,
        online.online_sfa_stack,
        temporal_stacks.temporal_sfa_stack,
    )


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore (idempotent; train.py imports this)."""
    from torch_sfa.envs import registry

    cs = ConfigStore.instance()
    cs.store(name="config_schema", node=Config)
    for name, dynamics in registry.TASKS.items():
        cs.store(group="task", name=f"{name}_schema", node=task_schema(name, dynamics.params_type))
    cs.store(group="features", name="features_schema", node=FeaturesConfig)
    for factory in stack_factories():
        cs.store(group="stack", name=f"{factory.__name__}_schema", node=builds(factory))
    cs.store(group="optimizer", name="fem_schema", node=FEMConfig)
    cs.store(group="optimizer", name="hill_climber_schema", node=HillClimberConfig)

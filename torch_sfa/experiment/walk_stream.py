"""The SFA phase's random walk as a deterministic stream of bounded chunks.

At 200x200 pixels the 96000 training frames are 15 GB of float32; ``WalkStream`` never holds
them. The contract:

- Calling a ``WalkStream`` returns a fresh iterator of ``WalkChunk``; every call gives
  exactly the same frames (``torch_sfa.fit`` runs one pass per fittable layer, the analysis
  one more).
- The walk is ``collect_walk_data``'s: all ``envs`` environments in one batch, seeded with
  ``derive_seed(seed, tag)``. It is stepped once and recorded as states (a few numbers per
  frame, `RecordedWalk`); every pass re-renders its chunks from them with the task's pure
  ``render`` (the renderer is cheaper than memory, and a batched render of any block needs
  no stepping). So any chunking gives ``collect_walk_data``'s frames.
- Chunks are blocks of ``plan.group_envs`` environments x ``plan.block_steps`` steps
  (``plan_chunks``): ``(G, S, D)`` float32 frames on the device, their driving force
  ``(G, S, F)`` and episode starts ``(G, S)``, split as evenly as the sizes allow.
- With a time frame (``task.time_frame``: pairs of frames), and for tasks that have no pure
  renderer (a Gymnasium env, ``GymTask``: its state is inside the emulator), each group of
  environments is instead its own walk, seeded by ``group_seed(seed, tag, g)`` (group 0:
  ``collect_walk_data``'s seed), re-stepped on every pass.
- Memory: one chunk of frames is at most ``chunk_mb`` MiB, whatever ``frames`` is; the
  chunk never holds fewer than ``MIN_BLOCK_STEPS`` steps of one env.
- A time difference across a block boundary is lost (MDP's SFANode does the same: its
  differences never cross chunks): a fraction 1/S of a sequence's differences. Blocks are
  kept at least ``GOOD_BLOCK_STEPS`` long where the walk is (at most 0.4% lost) before the
  budget goes to more environments per block.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from torch_sfa.seeding import derive_seed

#: a chunk holds at least this many steps of one environment, whatever the budget
MIN_BLOCK_STEPS = 16
#: blocks this long (or the whole walk) come first: at most 1/256 of the differences lost
GOOD_BLOCK_STEPS = 256
#: ``collect.stream: auto`` streams when the in-memory walk data would exceed this
STREAM_ABOVE_BYTES = 2 * 2**30
MIB = 2**20
FLOAT32_BYTES = 4


@dataclass(frozen=True)
class WalkChunk:
    """One block of one group of environments (float32 tensors on the stream's device)."""

    frames: Tensor  # (G, S, D)
    driving_force: Tensor  # (G, S, F)
    starts: Tensor  # (G, S) bool episode starts
    source: str  # what the stack reads: "frames" or "driving_force"
    group: int  # the group's index
    t0: int  # the block's first step in the group's walk

    @property
    def inputs(self) -> Tensor:
        """The stack's input: ``frames`` or ``driving_force`` (the same tensor)."""
        return self.frames if self.source == "frames" else self.driving_force

    @property
    def continued(self) -> bool:
        """True when the block continues its group's walk (its first row is no sequence
        start, only where ``starts`` says so)."""
        return self.t0 > 0


def _even_split(total: int, most: int) -> list[int]:
    """``total`` split into the fewest parts of at most ``most``, as equal as possible."""
    parts = math.ceil(total / most)
    small, extra = divmod(total, parts)
    return [small + 1] * extra + [small] * (parts - extra)


@dataclass(frozen=True)
class ChunkPlan:
    """How a walk of ``envs`` x ``steps`` is cut: group sizes and block lengths."""

    groups: tuple[int, ...]  # environments per group
    blocks: tuple[int, ...]  # steps per block (the same for every group)

    @property
    def group_envs(self) -> int:
        return max(self.groups)

    @property
    def block_steps(self) -> int:
        return max(self.blocks)

    @property
    def chunks(self) -> int:
        return len(self.groups) * len(self.blocks)


def plan_chunks(envs: int, steps: int, frame_dim: int, chunk_mb: float) -> ChunkPlan:
    """Groups and blocks whose frame chunks (G, S, frame_dim) float32 fit ``chunk_mb`` MiB.

    N = the frames the budget holds. Blocks of ``min(steps, GOOD_BLOCK_STEPS)`` steps first,
    then as many environments per group as N allows at that length (at least 1, at most
    ``envs``), then blocks as long as the rest of N allows (at least ``MIN_BLOCK_STEPS``,
    at most ``steps``); both split evenly.
    """
    budget = max(1, int(chunk_mb * MIB) // (FLOAT32_BYTES * frame_dim))
    good = min(steps, GOOD_BLOCK_STEPS)
    groups = _even_split(envs, min(envs, max(1, budget // good)))
    block = min(steps, max(MIN_BLOCK_STEPS, budget // max(groups)))
    return ChunkPlan(tuple(groups), tuple(_even_split(steps, block)))


def group_seed(seed: int, tag: str, group: int) -> int:
    """The seed of group ``group``'s envs and walk: group 0 gets ``collect_walk_data``'s
    ``derive_seed(seed, tag)``, so a one-group stream is its data exactly."""
    return derive_seed(seed, tag) if group == 0 else derive_seed(seed, tag, group)


def walk_bytes(frame_dim: int, forces: int, frames: int) -> int:
    """Bytes of ``frames`` in-memory walk frames and driving force (float32)."""
    return FLOAT32_BYTES * frames * (frame_dim + forces)


def should_stream(stream: bool | str, nbytes: int) -> bool:
    """``collect.stream``: true, false, or auto (above ``STREAM_ABOVE_BYTES``)."""
    if stream == "auto":
        return nbytes > STREAM_ABOVE_BYTES
    return bool(stream)


@dataclass(frozen=True)
class WalkStream:
    """``frames // envs`` random-walk steps of ``envs`` environments of ``task`` (an
    ``experiment.spec.Task``), as a re-runnable stream of ``WalkChunk`` (module docstring).
    ``stepping()`` is the context the environments are stepped in (e.g. a thread limit);
    it is left before each chunk is yielded."""

    task: Any
    frames: int
    envs: int
    seed: int
    device: torch.device
    chunk_mb: float
    source: str = "frames"
    tag: str = "collect"
    stepping: Callable[[], AbstractContextManager[Any]] = nullcontext

    @property
    def steps(self) -> int:
        return self.frames // self.envs

    @property
    def plan(self) -> ChunkPlan:
        return plan_chunks(self.envs, self.steps, math.prod(self.task.frame_shape), self.chunk_mb)

    @property
    def frames_collected(self) -> int:
        return self.steps * self.envs

    def __call__(self) -> Iterator[WalkChunk]:
        plan = self.plan
        if self.task.time_frame or not self._renders:  # re-walk each group (module doc)
            for g, n in enumerate(plan.groups):
                yield from self._group(g, n, plan.blocks)
            return
        walk = self.recorded
        e0 = 0
        for g, n in enumerate(plan.groups):
            t0 = 0
            for length in plan.blocks:
                yield walk.chunk(slice(e0, e0 + n), slice(t0, t0 + length), self.source, g)
                t0 += length
            e0 += n

    @property
    def _renders(self) -> bool:
        """Whether the task re-renders recorded states (a ``Dynamics``)."""
        from torch_sfa.envs import Dynamics
        from torch_sfa.envs.registry import get_dynamics

        return isinstance(get_dynamics(self.task.name), Dynamics)

    @functools.cached_property
    def recorded(self) -> RecordedWalk:
        """The whole walk of all ``envs`` environments as ``collect_walk_data`` runs it (one
        env batch, one seed), recorded once as states: every pass re-renders its chunks
        from them (a batched render of any block, no stepping)."""
        from torch_sfa.envs.registry import get_dynamics

        seed = derive_seed(self.seed, self.tag)
        env = self.task.make_env(self.envs, self.device, seed)
        walk = self.task.walk.make(seed)
        with self.stepping():
            obs, info = env.reset(seed=seed)
            kind = type(env.state)
            states, force, starts = _record(env, walk, obs, info, self.steps)
        dynamics = get_dynamics(self.task.name)
        return RecordedWalk(dynamics, self.task.params, kind, states, force, starts)

    def fit_chunks(self) -> Iterator[tuple[Tensor, Tensor]]:
        """A fresh iterable of ``(inputs, starts)`` pairs: a stream factory for
        ``torch_sfa.fit`` (pass the bound method)."""
        return ((c.inputs, c.starts) for c in self())

    def _group(self, g: int, n: int, blocks: tuple[int, ...]) -> Iterator[WalkChunk]:
        """One group's walk, seeded as ``collect_walk_data`` seeds its single env batch."""
        s = group_seed(self.seed, self.tag, g)
        env = self.task.make_env(n, self.device, s)
        walk = self.task.walk.make(s)
        with self.stepping():
            obs, info = env.reset(seed=s)
        t0 = 0
        for length in blocks:
            with self.stepping():
                chunk, obs, info = _walk_block(env, walk, obs, info, length)
            yield WalkChunk(*chunk, self.source, g, t0)
            t0 += length


@dataclass(frozen=True)
class RecordedWalk:
    """A walk's states ``(B, T)`` per state field, driving force ``(B, T, F)`` and episode
    starts ``(B, T)``; `chunk` renders any block of it. The frames equal the env's: the
    same pure ``render`` on the same states (batch-invariant: tests/envs/test_render.py)."""

    dynamics: Any
    params: Any
    state_type: type  # the task's state dataclass
    states: dict[str, Tensor]
    driving_force: Tensor
    starts: Tensor

    def chunk(self, envs: slice, steps: slice, source: str, group: int) -> WalkChunk:
        block = {k: v[envs, steps] for k, v in self.states.items()}
        n, length = self.starts[envs, steps].shape
        state = self.state_type(**{k: v.reshape(-1) for k, v in block.items()})
        frames = self.dynamics.render(state, self.params).to(torch.float32).reshape(n, length, -1)
        force = self.driving_force[envs, steps]
        return WalkChunk(frames, force, self.starts[envs, steps], source, group, steps.start)


@torch.no_grad()
def _record(
    env: Any, walk: Any, obs: Tensor, info: dict[str, Any], steps: int
) -> tuple[dict[str, Tensor], Tensor, Tensor]:
    """``steps`` steps of ``walk`` in ``env``, recording the state, driving force and
    episode start before each action (as ``collect`` records its frames)."""
    b = env.num_envs
    names = [f.name for f in dataclasses.fields(env.state)]
    states = {k: [] for k in names}
    force = torch.empty(b, steps, len(env.driving_force_names), device=env.device)
    starts = torch.empty(b, steps, device=env.device, dtype=torch.bool)
    for t in range(steps):
        state = env.state
        for k in names:
            states[k].append(getattr(state, k).clone())
        force[:, t] = env.driving_force
        starts[:, t] = info["episode_starts"]
        action = torch.as_tensor(walk(obs, env), device=env.device, dtype=env.dtype)
        obs, _, _, _, info = env.step(action)
    return {k: torch.stack(v, 1) for k, v in states.items()}, force, starts


@torch.no_grad()
def _walk_block(
    env: Any, walk: Any, obs: Tensor, info: dict[str, Any], length: int
) -> tuple[tuple[Tensor, Tensor, Tensor], Tensor, dict[str, Any]]:
    """``length`` more steps of ``walk`` in ``env`` from ``obs``/``info``, recorded as
    ``collect`` records them (the frame and state before each action, and its episode start
    flag), in float32; returns the block and the observation and info to go on from."""
    b = env.num_envs
    d = math.prod(env.observation_shape)
    f = len(env.driving_force_names)
    frames = torch.empty(b, length, d, device=env.device, dtype=torch.float32)
    force = torch.empty(b, length, f, device=env.device, dtype=torch.float32)
    starts = torch.empty(b, length, device=env.device, dtype=torch.bool)
    for t in range(length):
        frames[:, t] = obs.reshape(b, d)
        force[:, t] = env.driving_force
        starts[:, t] = info["episode_starts"]
        action = torch.as_tensor(walk(obs, env), device=env.device, dtype=env.dtype)
        obs, _, _, _, info = env.step(action)
    return (frames, force, starts), obs, info

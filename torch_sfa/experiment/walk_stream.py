"""The SFA phase's random walk as a deterministic stream of bounded chunks.

At 200x200 pixels the 96000 training frames are 15 GB of float32; ``WalkStream`` never holds
them. The contract:

- Calling a ``WalkStream`` returns a fresh iterator of ``WalkChunk``; every call re-creates
  the environments and walks from the same seeds, so every pass (``torch_sfa.fit`` runs one
  per fittable layer, the analysis one more) sees exactly the same frames.
- The ``envs`` environments run in groups of at most ``plan.group_envs``; group ``g`` is its
  own VectorEnv, seeded like ``collect_walk_data`` (``task.make_env``, ``task.walk.make``,
  ``env.reset``, all with one seed) by ``group_seed(seed, tag, g)``: ``derive_seed(seed,
  tag)`` for group 0, ``derive_seed(seed, tag, g)`` for the others. A stream of one group
  is therefore exactly ``collect_walk_data``'s data.
- Each group walks the full ``frames // envs`` steps, yielded in time blocks of at most
  ``plan.block_steps``: chunks of ``(G, S, D)`` float32 frames on the device, their driving
  force ``(G, S, F)`` and episode starts ``(G, S)``. Groups and blocks are split as evenly as
  the sizes allow.
- Memory: one chunk of frames is at most ``chunk_mb`` MiB (``plan_chunks``), whatever
  ``frames`` is; the chunk never holds fewer than ``MIN_BLOCK_STEPS`` steps of one env.
- A time difference across a block boundary is lost (MDP's SFANode does the same: its
  differences never cross chunks): a fraction 1/S of a sequence's differences. Blocks are
  kept at least ``GOOD_BLOCK_STEPS`` long where the walk is (at most 0.4% lost) before the
  budget goes to more environments per group (fewer, larger env steps).
"""

from __future__ import annotations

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
        for g, n in enumerate(plan.groups):
            yield from self._group(g, n, plan.blocks)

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

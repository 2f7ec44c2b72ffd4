"""The RL phase: rl.runs independent policy searches on the policy features.

Each generation is one batched rollout of ``rl.runs x rl.popsize x rl.episodes_per_sample``
environments: the optimizer asks ``popsize`` parameter vectors per search, each vector plays
``episodes_per_sample`` episodes (different starts, side by side in the batch) with its
LinearPolicy, and the mean return of its episodes is told back as its fitness.  Averaging
cuts the noise of a one-episode fitness for much less than the cost of as many extra
generations: a generation's time goes mostly to per-step overhead, not to the batch size
(docs/results.md, the near-optimal recipe).
``rl.episodes`` and the reward curve count every episode played.

A generation's environment seed and feature noise are derived from ``seed`` and the
generation number, so a run continued from a checkpoint draws exactly what an
uninterrupted one draws.

A drifting task (``drift``, `spec.Drift`) changes the envs' params from the generation that
starts at its episode on; an `online_phase.OnlineLearner` (``learner``) walks that world
before each generation, measures the policy features (``RlHistory.online``) and lets an
online stack learn.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor
from tqdm.auto import tqdm

from torch_sfa.experiment.features import PolicyFeatures
from torch_sfa.experiment.schema import RlConfig
from torch_sfa.seeding import derive_seed, seeded_generator


@dataclass
class RlHistory:
    """Everything the RL phase has done so far; saved in the checkpoint."""

    generation: int = 0
    returns: list[Tensor] = field(default_factory=list)  # per generation: (R, P * E) float
    stats: list[dict[str, float]] = field(default_factory=list)  # optimizer.stats() per gen
    steps: list[int] = field(default_factory=list)  # env steps per generation
    rollout_seconds: list[float] = field(default_factory=list)
    seconds: float = 0.0  # wall time of the RL phase, over all sessions
    online: list[dict[str, float]] = field(default_factory=list)  # per gen: name -> best |r|
    run_restarts: list[int] | None = None  # per run, where the optimizer restarts searches

    def state_dict(self) -> dict[str, Any]:
        return {
            "generation": self.generation,
            "returns": [r.cpu() for r in self.returns],
            "stats": list(self.stats),
            "steps": list(self.steps),
            "rollout_seconds": list(self.rollout_seconds),
            "seconds": self.seconds,
            "online": [dict(o) for o in self.online],
            "run_restarts": self.run_restarts,
        }

    @classmethod
    def from_state_dict(cls, d: dict[str, Any]) -> RlHistory:
        return cls(
            generation=int(d["generation"]),
            returns=list(d["returns"]),
            stats=list(d["stats"]),
            steps=list(d["steps"]),
            rollout_seconds=list(d["rollout_seconds"]),
            seconds=float(d["seconds"]),
            online=[dict(o) for o in d.get("online", [])],  # absent before online learning
            run_restarts=d.get("run_restarts"),  # absent before FEM's restarts
        )

    def episode_returns(self) -> Tensor:
        """(R, episodes done) returns, episode order within a generation kept."""
        if not self.returns:
            return torch.zeros(0, 0)
        return torch.cat([r.float() for r in self.returns], dim=1)


def common_start_groups(rl: RlConfig) -> Tensor:
    """``(runs x popsize x episodes_per_sample,)`` start groups of one generation's envs:
    env ``(r, p, e)`` is in group ``r * episodes_per_sample + e``, so the samples of a search
    play their e-th episodes from one start and differ only by their policies."""
    runs, pop, eps = rl.runs, rl.popsize, rl.episodes_per_sample
    groups = torch.arange(runs * eps).view(runs, 1, eps).expand(runs, pop, eps)
    return groups.reshape(-1)


def _stats(optimizer: Any) -> dict[str, float]:
    stats = getattr(optimizer, "stats", None)
    if stats is None:
        return {}
    out = {}
    for k, v in stats().items():
        try:
            out[k] = float(v)
        except (TypeError, ValueError):
            continue
    return out


class RlPhase:
    """The policy searches, their environments and their history.

    Args:
        features: the `PolicyFeatures` the policy reads.
        env: the vector env of all generations' episodes.
        make_optimizer: ``(center (R, n), seed) -> optimizer`` (FEM, the hill climber).
        rl: the `RlConfig` (runs, popsize, episodes per sample, ...).
        seed: the run's seed; every generation's draws derive from it.
        source: ``"frames"`` or ``"driving_force"``, what the features read.
        drift: a `spec.Drift` (the world's params from an episode on), or None.
        learner: an `online_phase.OnlineLearner` run before each generation, or None.

    ``env`` must hold ``rl.runs x rl.episodes_per_generation`` environments;
    ``make_optimizer(center, seed)`` builds the search from the (runs, n) zero center.
    ``stepping()`` is the context the rollouts run in (e.g. a thread limit).
    """

    def __init__(
        self,
        features: PolicyFeatures,
        env: Any,
        make_optimizer: Callable[[Tensor, int], Any],
        rl: RlConfig,
        *,
        seed: int,
        source: str = "frames",
        device: torch.device | str = "cpu",
        progress: bool = False,
        stepping: Callable[[], Any] = nullcontext,
        drift: Any = None,
        learner: Any = None,
    ) -> None:
        from torch_sfa.rl import LinearPolicy

        self.features = features.eval()
        self.env = env
        self.rl = rl
        self.seed, self.source, self.progress, self.stepping = seed, source, progress, stepping
        self.device = torch.device(device)
        self.runs, self.popsize = rl.runs, rl.popsize
        self.episodes_per_sample = rl.episodes_per_sample
        #: episodes each search plays per generation (popsize x episodes_per_sample)
        self.episodes_per_generation = rl.episodes_per_generation
        self.generations = rl.generations
        if env.num_envs != self.runs * self.episodes_per_generation:
            raise ValueError(
                f"RlPhase: env must hold rl.runs x rl.popsize x rl.episodes_per_sample = "
                f"{self.runs * self.episodes_per_generation} environments, got {env.num_envs}"
            )
        self.policy = LinearPolicy(features.out_features, bias=rl.bias)
        center = torch.zeros(self.runs, self.policy.num_params, device=self.device)
        self.optimizer = make_optimizer(center, derive_seed(seed, "opt"))
        self.max_steps = int(rl.max_steps or env.params.max_steps)  # build() checks one is set
        self.history = RlHistory()
        self.drift, self.learner = drift, learner
        self.start_groups = common_start_groups(rl) if rl.common_starts else None
        self.base_params = env.params  # the world before any drift

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue from a checkpoint loaded on the CPU: tensors move to the run's device,
        except generator states (which torch wants as CPU byte tensors)."""
        opt = {
            k: v.to(self.device) if isinstance(v, Tensor) and "generator" not in k else v
            for k, v in state["optimizer"].items()
        }
        self.optimizer.load_state_dict(opt)
        self.history = RlHistory.from_state_dict(state["history"])

    def state_dict(self) -> dict[str, Any]:
        return {"optimizer": self.optimizer.state_dict(), "history": self.history.state_dict()}

    @property
    def episodes_done(self) -> int:
        return self.history.generation * self.episodes_per_generation

    def step(self) -> Tensor:
        """Play one generation; return its episode returns (R, P * episodes_per_sample).
        The drift and the learner come first, outside ``stepping`` (the learner's update
        multiplies large matrices); the search and its rollout run inside it."""
        g = self.history.generation
        world = self.base_params
        if self.drift is not None:
            world = self.drift.params_at(self.episodes_done, self.base_params)
            self.env.params = world
        if self.learner is not None and len(self.history.online) == g:
            # not yet for this generation: a run interrupted while playing it saved the
            # stack after this step, so its resume must not learn from the walk twice
            self.history.online.append(self.learner.step(g, world))
        with self.stepping():
            return self._play(g)

    def _play(self, g: int) -> Tensor:
        """Play generation ``g``; an interruption inside it (SIGTERM lands mid-rollout, after
        ``ask`` has advanced the optimizer's generator) undoes its part, so the checkpoint
        written then holds the state after generation g - 1 and a resume plays g exactly as
        an uninterrupted run does."""
        snapshot = self.optimizer.state_dict()
        try:
            return self._play_generation(g)
        except KeyboardInterrupt:
            self._undo_generation(g, snapshot)
            raise

    def _undo_generation(self, g: int, snapshot: dict[str, Any]) -> None:
        """Back to the state after generation g - 1: the optimizer and the history (the
        online list keeps its entry for g, see ``step``)."""
        self.optimizer.load_state_dict(snapshot)
        h = self.history
        del h.returns[g:], h.stats[g:], h.steps[g:], h.rollout_seconds[g:]
        h.generation = g
        self._record_restarts()

    def _record_restarts(self) -> None:
        """The optimizer's restarts per run into the history (FEM has them, (R,))."""
        restarts = getattr(self.optimizer, "restarts", None)
        if restarts is not None:
            self.history.run_restarts = [int(v) for v in restarts.reshape(-1).tolist()]

    def _play_generation(self, g: int) -> Tensor:
        from torch_sfa.rl import rollout

        if self.features.noise_std > 0:
            noise_seed = derive_seed(self.seed, "rl-noise", g)
            self.features.generator = seeded_generator(noise_seed, self.device)
        samples = self.optimizer.ask(popsize=self.popsize)
        # each sample's episodes sit next to each other: (R, P * E, n)
        played = samples.repeat_interleave(self.episodes_per_sample, dim=-2)
        t0 = time.perf_counter()
        with torch.no_grad():
            result = rollout(
                self.env,
                self.features,
                played,
                self.max_steps,
                policy=self.policy,
                source=self.source,
                seed=derive_seed(self.seed, "rollout", g),
                start_groups=self.start_groups,
            )
        seconds = time.perf_counter() - t0
        returns = result.returns.detach().to(samples.dtype)
        fitness = returns.view(self.runs, self.popsize, self.episodes_per_sample).mean(-1)
        self.optimizer.tell(samples, fitness)
        h = self.history
        h.returns.append(returns.cpu())
        h.stats.append(_stats(self.optimizer))
        self._record_restarts()
        h.steps.append(int(result.lengths.sum()))  # env steps inside episodes
        h.rollout_seconds.append(seconds)
        h.generation = g + 1
        return returns

    def run(
        self,
        on_generation: Callable[[RlHistory, Tensor], None],
        save: Callable[[], None],
    ) -> bool:
        """Play the remaining generations; return False when stopped early (checkpointed)
        by ``rl.stop_after_episodes``.

        Checkpoints every ``rl.checkpoint_every`` generations and at the end. A
        KeyboardInterrupt (Ctrl-C, or SIGTERM turned into one by ``run_dir.on_signals``)
        writes a checkpoint of the last finished generation before it propagates, so an
        interruption or a preemption loses at most the generation in progress.
        """
        h = self.history
        per_gen = self.episodes_per_generation
        stop_after = self.rl.stop_after_episodes
        bar = tqdm(
            total=self.generations * per_gen,
            initial=h.generation * per_gen,
            desc="rl",
            unit="episode",
            disable=not self.progress,
        )
        try:
            while h.generation < self.generations:
                t0 = time.perf_counter()
                returns = self.step()
                h.seconds += time.perf_counter() - t0
                on_generation(h, returns)
                bar.update(per_gen)
                bar.set_postfix(reward=f"{float(returns.mean()):.2f}")
                if stop_after is not None and self.episodes_done >= stop_after:
                    if h.generation < self.generations:
                        save()
                        return False
                if h.generation % self.rl.checkpoint_every == 0 or h.generation == self.generations:
                    save()
        except KeyboardInterrupt:
            save()
            raise
        finally:
            bar.close()
        return True

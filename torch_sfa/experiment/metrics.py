"""metrics.json and the terminal summary of a finished run."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from torch_sfa.experiment.rl_phase import RlHistory
from torch_sfa.experiment.sfa_phase import SfaAnalysis


def summarize(history: RlHistory, analysis: SfaAnalysis) -> dict[str, Any]:
    """The run's metrics.

    - ``final_reward``: mean over runs of the last episode's reward.
    - ``last10_reward``: mean over runs and the last 10% of the episodes (at least one).
    - ``best_reward``: the best point of the mean-over-runs reward curve;
      ``best_episode_reward``: the best single episode of any run.
    - ``correlation``: per driving-force component, the output feature with the largest |r|
      on fresh random-walk data and its signed Pearson r.
    - ``eta_features`` (every output feature, in output order), ``eta_driving_force``,
      ``eta_input_min`` (slowest non-constant input), ``k`` and the ``selected`` indices.
    - ``env_steps_per_s``: RL environment steps over the seconds spent in rollouts.
    - ``reward_curve`` / ``reward_curve_std``: per episode, the mean and the std over runs
      (``rl.episodes`` floats each), so a sweep can be plotted from metrics.json alone;
      ``last500_reward``: mean over runs and the last 500 episodes (all when fewer);
      ``run_last500_reward``: that mean per run (``runs`` floats), e.g. for the fraction of
      runs that play near-optimally.
    - ``run_restarts`` (where the optimizer restarts searches, FEM): restarts per run.
    - ``online_corr`` (only with ``online.frames`` > 0): per driving-force component, the
      policy features' best |r| at the start of each generation (prequential, on the
      online walk of that generation's world).
    """
    r = history.episode_returns()
    episodes = r.shape[1]
    tail = max(1, math.ceil(episodes / 10))
    curve = r.mean(0)
    spread = r.std(0, correction=0) if r.shape[0] > 0 else curve
    last500 = r[:, -min(500, episodes) :] if episodes else r
    steps, roll = sum(history.steps), sum(history.rollout_seconds)
    metrics = {
        "final_reward": float(r[:, -1].mean()),
        "last10_reward": float(r[:, -tail:].mean()),
        "best_reward": float(curve.max()),
        "best_episode_reward": float(r.max()),
        "last500_reward": float(last500.mean()),
        "run_last500_reward": [float(v) for v in last500.mean(1).tolist()],
        "reward_curve": [float(v) for v in curve.tolist()],
        "reward_curve_std": [float(v) for v in spread.tolist()],
        **analysis.to_json(),
        "runs": int(r.shape[0]),
        "episodes": int(episodes),
        "env_steps": int(steps),
        "rl_seconds": float(history.seconds),
        "env_steps_per_s": float(steps / roll) if roll > 0 else 0.0,
    }
    if history.run_restarts is not None:
        metrics["run_restarts"] = list(history.run_restarts)
    if history.online:  # per driving-force component: the best |r| per generation
        names = history.online[0].keys()
        metrics["online_corr"] = {n: [float(o[n]) for o in history.online] for n in names}
    return metrics


def summary_text(metrics: Mapping[str, Any], title: str, output_dir: str) -> str:
    corr = ", ".join(
        f"{name}: #{c['feature']} r={c['corr']:+.2f}" for name, c in metrics["correlation"].items()
    )
    return "\n".join(
        [
            f"== {title}: {metrics['runs']} runs x {metrics['episodes']} episodes ==",
            f"reward: final {metrics['final_reward']:.3f} | last 10% "
            f"{metrics['last10_reward']:.3f} | best mean {metrics['best_reward']:.3f}",
            f"features: k={metrics['k']} of {metrics['num_features']} "
            f"(slowest input eta {metrics['eta_input_min']:.2f}); "
            f"selected {metrics['selected_features']}",
            f"correlation: {corr}",
            f"time: fit {metrics['fit_seconds']:.1f} s, RL {metrics['rl_seconds']:.1f} s, "
            f"{metrics['env_steps_per_s']:,.0f} env steps/s",
            f"outputs: {output_dir}",
        ]
    )

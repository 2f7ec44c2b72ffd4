"""Least-squares ceiling of a train.py Pong run: can a linear policy on its features play well?

Loads a finished (or interrupted) ``python train.py task=pong ...`` run: its config from
``.hydra/overrides.yaml`` (composed again, and checked against the checkpoint's), its fitted
policy features from ``checkpoint.pt`` (``torch_sfa.experiment.checkpoint.load``,
``weights_only=True``) and its ``metrics.json``. On the run's own SFA-phase training data
(collected again: the same seed gives the same frames) it fits, by least squares, the
deadbeat tracker ``(ball_y - paddle_y) / paddle_speed`` (unclamped; linear in the driving
force, where it scores 10 of 10 on Pong easy) on the k policy features, then plays
``--episodes`` episodes with that fixed linear policy. The reward tells whether the policy
class *can* play near-optimally on these features, independent of the search.

    python train.py task=pong features.k=32 rl.runs=1 rl.episodes=10
    python benchmarks/results_ceiling.py outputs/runs/<that run>
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
import yaml
from hydra import compose, initialize_config_dir

from torch_sfa.errors import ConfigError
from torch_sfa.experiment import Experiment, build, checkpoint
from torch_sfa.experiment.sfa_phase import collect_walk_data, restore_features
from torch_sfa.rl import rollout
from torch_sfa.seeding import derive_seed

ROOT = Path(__file__).resolve().parents[1]


def load_run(run_dir: Path) -> tuple[Experiment, dict]:
    """The run's Experiment (its overrides composed again) and its checkpoint."""
    overrides = yaml.safe_load((run_dir / ".hydra" / "overrides.yaml").read_text()) or []
    overrides = [o for o in overrides if not o.split("=", 1)[0].lstrip("+~").startswith("hydra")]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[*overrides, f"paths.output_dir={run_dir}"])
    exp = build(cfg)
    ckpt = checkpoint.load(run_dir / checkpoint.FILENAME)
    diff = checkpoint.config_diff(ckpt["config"], exp.config)
    if diff:
        raise ConfigError("run", str(run_dir), f"its checkpoint has another config: {diff[:5]}")
    return exp, ckpt


@torch.no_grad()
def ceiling(exp: Experiment, ckpt: dict, episodes: int) -> dict[str, float]:
    """R^2 of the least-squares tracker on the features, and its mean reward."""
    if exp.task.name != "pong":
        raise ConfigError("task.name", exp.task.name, "the tracker ceiling is defined for Pong")
    features = restore_features(exp, ckpt["pipeline"])
    noise, features.noise_std = features.noise_std, 0.0
    data = collect_walk_data(
        exp.task,
        frames=exp.collect.frames,
        envs=exp.collect.envs,
        seed=exp.seed,
        device=exp.device,
        source=exp.features.source,
        tag="collect",
    )
    f = features(data.inputs.to(exp.device)).reshape(-1, features.out_features).double()
    df = data.driving_force.reshape(-1, data.driving_force.shape[-1]).double().to(f.device)
    names = exp.task.driving_force_names
    ball_y, paddle_y = df[:, names.index("ball_y")], df[:, names.index("paddle_y")]
    target = (ball_y - paddle_y) / exp.task.params.paddle_speed  # the policy clamps; don't
    a = torch.cat([f, torch.ones_like(f[:, :1])], 1) if exp.rl.bias else f
    w = torch.linalg.lstsq(a, target[:, None]).solution[:, 0]
    r2 = 1 - ((a @ w - target) ** 2).mean() / target.var(correction=0)
    features.noise_std = noise  # play with the features the RL phase had
    env = exp.task.make_env(episodes, exp.device, derive_seed(exp.seed, "ceiling"))
    params = w.float().expand(1, episodes, -1).contiguous()
    steps = int(exp.rl.max_steps or env.params.max_steps)
    played = rollout(env, features, params, steps, source=exp.features.source, seed=0)
    return {"r2": float(r2), "reward": float(played.returns.mean()), "norm": float(w.norm())}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="train.py run directories")
    ap.add_argument("--episodes", type=int, default=1000, help="episodes the fixed policy plays")
    args = ap.parse_args(argv)
    for run_dir in args.runs:
        try:
            exp, ckpt = load_run(run_dir)
            c = ceiling(exp, ckpt, args.episodes)
        except (ConfigError, OSError) as err:
            sys.exit(f"results_ceiling: {run_dir}: {err}")
        metrics = run_dir / "metrics.json"
        searched = (
            json.loads(metrics.read_text()).get("last500_reward") if metrics.exists() else None
        )
        found = "" if searched is None else f"; the run's search: last-500 {searched:.3f}"
        k = ckpt["pipeline"]["index"].numel()
        print(
            f"{run_dir} ({exp.features.name} k={k}): linear imitation of the tracker: R^2 "
            f"{c['r2']:.3f}, reward {c['reward']:.3f} (|w| {c['norm']:.2f}){found}"
        )


if __name__ == "__main__":
    main()

"""Least-squares ceiling of a train.py run: can a linear policy on its features play well?

Loads a finished (or interrupted) ``python train.py task=pong ...`` run: its config from
``.hydra/overrides.yaml`` (composed again, and checked against the checkpoint's), its fitted
policy features from ``checkpoint.pt`` (``torch_sfa.experiment.checkpoint.load``,
``weights_only=True``) and its ``metrics.json``. On the run's own SFA-phase training data
(collected again: the same seed gives the same frames) it fits, by least squares, a
tracker (`tracker`: on Pong the deadbeat ``(ball_y - paddle_y) / paddle_speed``, unclamped,
linear in the driving force, where it scores 10 of 10 on Pong easy; on ALE Pong the paddle
to the ball's RAM height, fitted on the frames with the ball in play) on the k policy
features, then plays ``--episodes`` episodes with that fixed linear policy. The reward
tells whether the policy class *can* play well on these features, independent of the
search; on a driving-force run the fit is the tracker itself.

    python train.py task=pong features.k=32 rl.runs=1 rl.episodes=10
    python benchmarks/results_ceiling.py outputs/runs/<that run>

``--imitate TEACHER`` fits another target instead: the pre-activation of the best policy
(the FEM center of the run with the highest last-500 mean) that a driving-force run of the
same task found, computed on this run's walk data through the teacher's own features. On
Pong hard, where the tracker is no good policy, that asks whether the student's features
can express what FEM found on the state (or on part of it, ``features.components``); the
line also gives the teacher policy's own reward, played here on the same episodes. The
imitation works on every task (cart-pole too); the tracker is Pong's and ALE Pong's.
Temporal features (``features.deltas``) get the walk's episode starts, as in a rollout.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import open_dict

from torch_sfa.envs.ale_pong import PADDLE_TO_BALL, PIXELS_PER_ACTION
from torch_sfa.errors import ConfigError
from torch_sfa.experiment import Experiment, build, checkpoint
from torch_sfa.experiment.sfa_phase import collect_walk_data, restore_features
from torch_sfa.rl import rollout
from torch_sfa.seeding import derive_seed

ROOT = Path(__file__).resolve().parents[1]
TRACKER_WHY = "the tracker ceiling is defined for Pong and ALE Pong (--imitate works on every task)"


def load_run(run_dir: Path) -> tuple[Experiment, dict]:
    """The run's Experiment (its overrides composed again) and its checkpoint."""
    overrides = yaml.safe_load((run_dir / ".hydra" / "overrides.yaml").read_text()) or []
    overrides = [o for o in overrides if not o.split("=", 1)[0].lstrip("+~").startswith("hydra")]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    with open_dict(cfg):  # not an override: a multirun job's dir name has = and ,
        cfg.paths.output_dir = str(run_dir)
    exp = build(cfg)
    ckpt = checkpoint.load(run_dir / checkpoint.FILENAME)
    diff = checkpoint.config_diff(ckpt["config"], exp.config)
    if diff:
        raise ConfigError("run", str(run_dir), f"its checkpoint has another config: {diff[:5]}")
    return exp, ckpt


@torch.no_grad()
def ceiling(
    exp: Experiment,
    ckpt: dict,
    episodes: int,
    teacher: Teacher | None = None,
) -> dict[str, float]:
    """R^2 of the least-squares fit of the target (the tracker, or ``teacher``'s best policy)
    on the run's features, and the mean reward of the fitted linear policy."""
    if teacher is None and exp.task.name not in TRACKERS:  # before the long work
        raise ConfigError("task.name", exp.task.name, TRACKER_WHY)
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
    starts = data.starts.to(exp.device)
    f = features(data.inputs.to(exp.device), starts).reshape(-1, features.out_features).double()
    df = data.driving_force.reshape(-1, data.driving_force.shape[-1]).double().to(f.device)
    result: dict[str, float] = {}
    rows = torch.ones(f.shape[0], dtype=torch.bool, device=f.device)
    if teacher is None:
        target, rows = tracker(exp.task.name, exp.task.params, exp.task.driving_force_names, df)
    else:
        if teacher.exp.task.params != exp.task.params:
            why = "is a run of another task setting"
            raise ConfigError("--imitate", teacher.exp.task.name, why)
        w_teacher = teacher.center.to(exp.device)
        tf = teacher.features(data.driving_force.to(exp.device), starts)
        tf = _with_bias(tf.reshape(-1, teacher.features.out_features).double(), teacher.exp)
        target = tf @ w_teacher.double()
        # on this run's episodes, beside the fitted policy
        result["teacher_reward"] = _play(
            exp, teacher.features, w_teacher, episodes, "driving_force"
        )
    a, target = _with_bias(f, exp)[rows], target[rows]
    w = torch.linalg.lstsq(a, target[:, None]).solution[:, 0]
    r2 = 1 - ((a @ w - target) ** 2).mean() / target.var(correction=0)
    features.noise_std = noise  # play with the features the RL phase had
    reward = _play(exp, features, w, episodes, exp.features.source)
    return {**result, "r2": float(r2), "reward": reward, "norm": float(w.norm())}


def _pong_tracker(params: Any, col: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    rows = torch.ones_like(col["ball_y"], dtype=torch.bool)
    return (col["ball_y"] - col["paddle_y"]) / params.paddle_speed, rows  # the policy clamps


def _ale_pong_tracker(
    params: Any, col: dict[str, torch.Tensor]
) -> tuple[torch.Tensor, torch.Tensor]:
    target = (col["paddle_y"] + PADDLE_TO_BALL - col["ball_y"]) / PIXELS_PER_ACTION
    return target, col["ball_in_play"] > 0


#: the tasks with a tracker (`tracker`)
TRACKERS = {"pong": _pong_tracker, "ale_pong": _ale_pong_tracker}


def tracker(
    task: str, params: Any, names: tuple[str, ...], df: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The tracking controller's action on driving-force rows ``df`` (N, D), and the rows
    where it is defined.

    Pong: the deadbeat ``(ball_y - paddle_y) / paddle_speed`` on every row. ALE Pong: the
    paddle to the ball's height, ``(paddle_y + PADDLE_TO_BALL - ball_y) / PIXELS_PER_ACTION``
    (up is positive; `torch_sfa.envs.ale_pong`'s constants), on the rows with the ball in
    play (out of play its RAM y is 0, not a position)."""
    if task not in TRACKERS:
        raise ConfigError("task.name", task, TRACKER_WHY)
    return TRACKERS[task](params, {name: df[:, i] for i, name in enumerate(names)})


def _with_bias(f: torch.Tensor, exp: Experiment) -> torch.Tensor:
    return torch.cat([f, torch.ones_like(f[:, :1])], 1) if exp.rl.bias else f


@dataclass(frozen=True)
class Teacher:
    """A driving-force run: its Experiment, fitted features and the FEM center of its best
    run (the highest last-500 mean)."""

    exp: Experiment
    features: torch.nn.Module
    center: torch.Tensor


def load_teacher(run_dir: Path) -> Teacher:
    """The `Teacher` of a driving-force run directory (its features restored once)."""
    teacher, ckpt = load_run(run_dir)
    if teacher.features.source != "driving_force":
        why = "must be a driving-force run (features.source=driving_force)"
        raise ConfigError("--imitate", teacher.features.name, why)
    per_run = json.loads((run_dir / "metrics.json").read_text()).get("run_last500_reward")
    if not per_run:
        raise ConfigError("--imitate", str(run_dir), "its metrics.json has no run_last500_reward")
    best = max(range(len(per_run)), key=per_run.__getitem__)
    center = ckpt["rl"]["optimizer"]["center"][best]
    return Teacher(teacher, restore_features(teacher, ckpt["pipeline"]), center)


def _play(exp: Experiment, features, w: torch.Tensor, episodes: int, source: str) -> float:
    """Mean return of ``episodes`` episodes of the fixed linear policy ``w`` on ``features``
    (``source`` = what the features read; the same env seed for every policy)."""
    env = exp.task.make_env(episodes, exp.device, derive_seed(exp.seed, "ceiling"))
    params = w.float().expand(1, episodes, -1).contiguous()
    steps = int(exp.rl.max_steps or env.params.max_steps)
    played = rollout(env, features, params, steps, source=source, seed=0)
    return float(played.returns.mean())


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="train.py run directories")
    ap.add_argument("--episodes", type=int, default=1000, help="episodes the fixed policy plays")
    ap.add_argument(
        "--imitate", type=Path, help="a driving-force run whose best policy is the target"
    )
    args = ap.parse_args(argv)
    try:
        teacher = None if args.imitate is None else load_teacher(args.imitate)
    except (ConfigError, OSError) as err:
        sys.exit(f"results_ceiling: {args.imitate}: {err}")
    target = "the tracker" if teacher is None else f"the best policy of {args.imitate}"
    for run_dir in args.runs:
        try:
            exp, ckpt = load_run(run_dir)
            c = ceiling(exp, ckpt, args.episodes, teacher)
        except (ConfigError, OSError) as err:
            sys.exit(f"results_ceiling: {run_dir}: {err}")
        metrics = run_dir / "metrics.json"
        searched = (
            json.loads(metrics.read_text()).get("last500_reward") if metrics.exists() else None
        )
        found = "" if searched is None else f"; the run's search: last-500 {searched:.3f}"
        k = ckpt["pipeline"]["index"].numel()
        own = "" if teacher is None else f"; the teacher's policy: {c['teacher_reward']:.3f}"
        print(
            f"{run_dir} ({exp.features.name} k={k}): linear imitation of {target}: R^2 "
            f"{c['r2']:.3f}, reward {c['reward']:.3f} (|w| {c['norm']:.2f}){found}{own}"
        )


if __name__ == "__main__":
    main()

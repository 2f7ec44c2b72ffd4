"""ALE Pong (task=ale_pong): slow features of the real frames and FEM on them, against FEM on
the RAM driving force and on PCA, from one ``train.py -m`` sweep.

    python benchmarks/results_ale_pong.py --sweep-dir outputs/multirun/ale_pong_rl \\
        --launch task=ale_pong features=driving_force,pca,sfa rl.runs=3 rl.episodes=200 seed=0

(without ``--launch`` it reads an existing sweep, or one run's dir). Per job it reads
``metrics.json`` (the run's correlations on all held-out frames, its rewards), then rebuilds
the fitted policy features from ``checkpoint.pt`` (``weights_only``) to add:

- the best |corr| of the policy's features with ball_x and ball_y on the held-out frames
  where the ball is in play (``ball_in_play``: between points RAM[54] is 0 and the ball has
  no position), the same walk the run analysed, re-run from its seeds;
- the full-game score (to 21 points, no step cap but ALE's) of each run's final policy
  (its FEM center), one game per run.

A random policy (a uniform action in [-1, 1] each step) gives the baseline, on the fitness
episodes of the config (``task.max_steps``) and on full games. "of RAM" is the share of
the RAM policy's improvement over random that a feature set reaches (last 10% of episodes).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import torch
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))

from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import open_dict  # noqa: E402
from results_fig4_9 import launch  # noqa: E402

import torch_sfa as ts  # noqa: E402
from torch_sfa.envs import make_env  # noqa: E402
from torch_sfa.envs.ale_pong import DRIVING_FORCE_NAMES  # noqa: E402
from torch_sfa.errors import ConfigError  # noqa: E402
from torch_sfa.experiment import build, checkpoint  # noqa: E402
from torch_sfa.experiment.sfa_phase import experiment_walk_data, restore_features  # noqa: E402
from torch_sfa.rl import rollout  # noqa: E402
from torch_sfa.seeding import seeded_generator  # noqa: E402

CONF = Path(__file__).resolve().parents[1] / "conf"
IN_PLAY = DRIVING_FORCE_NAMES.index("ball_in_play")
COLUMNS = {name: i for i, name in enumerate(DRIVING_FORCE_NAMES)}
FULL_GAME = 27000  # agent steps: ALE's 108,000 emulator frames at frame skip 4


def experiment(job: Path):
    """The job's ``Experiment``, composed again from its overrides (nothing is written)."""
    overrides = yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text())
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        keep = [o for o in overrides if not o.startswith("hydra.")]
        cfg = compose("config", overrides=[*keep, "device=cpu"])
    with open_dict(cfg):
        cfg.paths.output_dir = str(job)
    return build(cfg)


def checked_run(job: Path, script: str, frames: bool = False):
    """A ``task=ale_pong`` run's ``Experiment`` and checkpoint, for the scripts that read
    one run at a time; ``frames``: its features must read the frames.

    Raises:
        SystemExit: ``"<script>: <job>: <why>"`` for no run there, another task, or (with
            ``frames``) features that read the RAM.
    """
    try:
        exp = experiment(job)
        if exp.task.name != "ale_pong":
            raise ConfigError("task.name", exp.task.name, "must be ale_pong")
        if frames and feature_source(exp) != "frames":
            raise ConfigError("features.source", feature_source(exp), "must be frames")
        return exp, checkpoint.load(job / checkpoint.FILENAME)
    except (ConfigError, OSError) as err:
        raise SystemExit(f"{script}: {job}: {err}") from err


def feature_source(exp) -> str:
    """What the run's features read: ``"frames"`` or ``"driving_force"``."""
    return str(getattr(exp.features.source, "value", exp.features.source))


def final_policies(exp, ckpt: dict) -> tuple[torch.nn.Module, torch.Tensor]:
    """The run's fitted policy features and the final policy (FEM center) of each of its
    searches, ``(R, n)``, from its checkpoint."""
    return restore_features(exp, ckpt["pipeline"]), ckpt["rl"]["optimizer"]["center"].float()


def in_play_correlations(exp, features) -> dict[str, float]:
    """Best |corr| of the policy's features with each driving-force column on the run's
    held-out walk, rows with the ball in play."""
    data = experiment_walk_data(exp, "analysis")
    x = data.inputs.reshape(-1, data.inputs.shape[-1])
    force = data.driving_force.reshape(-1, data.driving_force.shape[-1]).double()
    with torch.inference_mode():
        y = torch.cat([features(b) for b in x.split(4096)]).double()
    keep = force[:, IN_PLAY] > 0
    _, corr = ts.best_correlations(y[keep], force[keep])
    return {n: abs(float(c)) for n, c in zip(DRIVING_FORCE_NAMES, corr, strict=True)}


def games(exp, features, params: torch.Tensor | None, episodes: int, max_steps: int, seed: int):
    """Returns of ``episodes`` episodes (``params`` (R, n): one per run) or of a random
    policy (params None)."""
    runs = episodes if params is None else params.shape[0]
    cap = None if max_steps == FULL_GAME else max_steps  # full games: ALE's own end only
    task = dataclasses.replace(exp.task.params, max_steps=cap)
    env = make_env("ale_pong", runs, task, seed=seed, reuse_buffers=True)
    try:
        if params is None:
            gen = seeded_generator(seed, torch.device("cpu"))

            def policy(theta, f):
                return 2.0 * torch.rand(f.shape[0], generator=gen) - 1.0

            theta = torch.zeros(1, runs, 1)
            result = rollout(env, None, theta, max_steps, policy=policy, source="driving_force")
        else:
            result = rollout(env, features, params[None], max_steps, source=feature_source(exp))
    finally:
        env.close()
    return result.returns.reshape(-1)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sweep-dir", type=Path, required=True)
    p.add_argument("--launch", nargs=argparse.REMAINDER, help="train.py -m overrides to run first")
    p.add_argument("--random-episodes", type=int, default=30)
    args = p.parse_args(argv)
    if args.launch:
        launch(args.sweep_dir, args.launch)
    if (args.sweep_dir / "metrics.json").is_file():  # one run's dir
        jobs = [args.sweep_dir]
    else:
        jobs = sorted(j for j in args.sweep_dir.iterdir() if (j / "metrics.json").is_file())
    if not jobs:
        raise SystemExit(f"no finished jobs under {args.sweep_dir}")
    torch.set_num_threads(1)
    rows, baseline = [], None
    for job in jobs:
        metrics = json.loads((job / "metrics.json").read_text())
        exp = experiment(job)
        ckpt = checkpoint.load(job / checkpoint.FILENAME)
        features, center = final_policies(exp, ckpt)
        source = feature_source(exp)
        corr = in_play_correlations(exp, features) if source == "frames" else {}
        full = games(exp, features, center, 0, FULL_GAME, seed=123)
        if baseline is None:
            fitness_steps = int(exp.rl.max_steps or exp.task.params.max_steps)
            fit = games(exp, None, None, args.random_episodes, fitness_steps, seed=7)
            game = games(exp, None, None, 3, FULL_GAME, seed=8)
            baseline = (float(fit.mean()), float(game.mean()))
        overrides = yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text())
        extra = [o for o in overrides if o.startswith("task.")]
        label = exp.features.name + (f" ({', '.join(extra)})" if extra else "")
        rows.append((label, metrics, corr, full))
    ram = next((m["last10_reward"] for n, m, _, _ in rows if n.startswith("driving_force")), None)
    print(f"random policy: fitness episodes {baseline[0]:.2f}, full games {baseline[1]:.2f}")
    head = [
        "features",
        "last 10%",
        "final",
        "of RAM",
        "full games",
        "corr (all frames)",
        "corr (ball in play)",
    ]
    print("| " + " | ".join(head) + " |\n" + "|---" * len(head) + "|")
    for name, m, corr, full in rows:
        gain = None if ram is None else ram - baseline[0]
        share = (
            ""
            if gain is None
            else "n/a (RAM not above random)"
            if gain <= 0
            else (f"{(m['last10_reward'] - baseline[0]) / gain:.0%}")
        )
        allc = " / ".join(
            f"{abs(m['correlation'][n]['corr']):.3f}" for n in DRIVING_FORCE_NAMES[:3]
        )
        inplay = " / ".join(f"{corr[n]:.3f}" for n in DRIVING_FORCE_NAMES[:2]) if corr else ""
        scores = ", ".join(f"{float(s):+.0f}" for s in full)
        print(
            f"| {name} | {m['last10_reward']:.2f} | {m['final_reward']:.2f} | {share} | "
            f"{scores} | {allc} | {inplay} |"
        )
    print(
        "corr: best |corr| of the policy's features with ball_x / ball_y / paddle_y (all "
        "frames) and ball_x / ball_y (in play), held-out walk"
    )


if __name__ == "__main__":
    main()

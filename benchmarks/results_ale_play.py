"""What a policy plays on ALE Pong: the points it wins and loses, and what on the RAM its
action follows.

    python benchmarks/results_ale_play.py outputs/runs/<a task=ale_pong run> ... --episodes 30

It first plays the hand-written linear policies on the RAM of `REFERENCES`: the ball tracker
(`results_ceiling.py`'s target: the paddle to the ball's height), the opponent follower (the
paddle to the built-in opponent's height, which the opponent keeps near the ball's) and a
still paddle (no-op). Then, for each ``train.py`` run given, the final policy (the FEM
center) of each of its searches, on its own features, restored from ``checkpoint.pt``
(``weights_only``). Every policy plays ``--episodes`` fitness episodes (the run's
``rl.max_steps`` or ``task.max_steps`` agent steps) from the same env seed. Per policy it
prints the return per episode, the points won and lost, the share of down / no-op / up, and,
on the steps with the ball in play, the least-squares fit of the policy's value (the linear
policy's output, before the action map clamps and bins it) on the RAM's ball x, ball y,
paddle y and opponent y: its R^2 and coefficients, and the value's correlation with the two
trackers' values.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path
from typing import Any, NamedTuple

import torch
from torch import Tensor

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))

from hydra import compose, initialize_config_dir  # noqa: E402
from results_ale_pong import (  # noqa: E402
    COLUMNS,
    CONF,
    checked_run,
    feature_source,
    final_policies,
)
from results_ceiling import tracker  # noqa: E402

from torch_sfa.envs import make_env  # noqa: E402
from torch_sfa.envs.action_maps import DiscreteActions  # noqa: E402
from torch_sfa.envs.ale_pong import (  # noqa: E402
    DRIVING_FORCE_NAMES,
    PADDLE_TO_BALL,
    PIXELS_PER_ACTION,
)
from torch_sfa.experiment import build  # noqa: E402
from torch_sfa.rl import rollout  # noqa: E402

POSITIONS = ("ball_x", "ball_y", "paddle_y", "opponent_y")

#: linear policies on the RAM driving force (its columns, then a bias), in actions: up is
#: positive, and a value beyond 1/3 moves the paddle (`DiscreteActions`)
REFERENCES = {
    "ball tracker": {"paddle_y": 1.0, "ball_y": -1.0, "bias": PADDLE_TO_BALL},
    "opponent follower": {"paddle_y": 1.0, "opponent_y": -1.0},
    "still paddle (no-op)": {},
}
#: the action map's bins as indices (0 down, 1 no-op, 2 up): the share of each move
BINS = DiscreteActions((0, 1, 2))


def reference_params(weights: dict[str, float]) -> Tensor:
    """A `REFERENCES` entry as `LinearPolicy` parameters on the RAM driving force."""
    w = torch.zeros(len(DRIVING_FORCE_NAMES) + 1)
    for name, value in weights.items():
        w[-1 if name == "bias" else COLUMNS[name]] = value / PIXELS_PER_ACTION
    return w


class Recorder:
    """An env that keeps, for every step, the RAM state the action was chosen on, the
    action, the reward and which episodes were active; everything else is the env's."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.states: list[Tensor] = []
        self.actions: list[Tensor] = []
        self.rewards: list[Tensor] = []
        self.active: list[Tensor] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        out = self.env.reset(*args, **kwargs)
        self.states = [self.env.driving_force.clone()]
        return out

    def step(self, action: Tensor, active: Tensor | None = None) -> Any:
        out = self.env.step(action, active=active)
        on = torch.ones_like(out[1], dtype=torch.bool) if active is None else active
        self.actions.append(action.detach().clone())
        self.rewards.append(out[1].clone())
        self.active.append(on.clone())
        self.states.append(self.env.driving_force.clone())
        return out


class Play(NamedTuple):
    """What `summary` reports for one policy (means over its episodes)."""

    ret: float
    won: float
    lost: float
    moves: tuple[float, float, float]  # down, no-op, up
    r2: float
    coef: tuple[float, ...]  # on POSITIONS, in actions per pixel
    corr_ball: float
    corr_opponent: float


def play(
    exp: Any, features: Any, params: Tensor, episodes: int, source: str, seed: int
) -> Recorder:
    """``episodes`` fitness episodes of each policy of ``params`` (R, n), all from the env
    seed ``seed``; the recorded env."""
    runs = params.shape[0]
    steps = int(exp.rl.max_steps or exp.task.params.max_steps)
    task = dataclasses.replace(exp.task.params, max_steps=steps)
    env = Recorder(make_env("ale_pong", runs * episodes, task, seed=seed, reuse_buffers=True))
    try:
        theta = params.float().repeat_interleave(episodes, 0)[None]
        rollout(env, features, theta.contiguous(), steps, source=source, seed=seed)
    finally:
        env.env.close()
    return env


def summary(rec: Recorder, runs: int) -> list[Play]:
    """Per policy (the env's episodes in ``runs`` consecutive blocks): `Play`."""
    on = torch.stack(rec.active)  # (T, N)
    r = torch.stack(rec.rewards).double() * on  # an ended episode's steps count for nothing
    state = torch.stack(rec.states[:-1]).double()  # what each action was chosen on
    a = torch.stack(rec.actions).double()
    col = {name: state[..., i] for name, i in COLUMNS.items()}
    ball = tracker("ale_pong", None, DRIVING_FORCE_NAMES, state.flatten(0, 1))[0]
    ball = ball.reshape(state.shape[:2])
    bins = torch.from_numpy(BINS(a.flatten())).reshape(a.shape)
    opponent = (col["paddle_y"] - col["opponent_y"]) / PIXELS_PER_ACTION
    out = []
    for block in torch.arange(r.shape[1]).chunk(runs):
        rb, ob, ab, bb = r[:, block], on[:, block], a[:, block], bins[:, block]
        keep = ob & (col["ball_in_play"][:, block] > 0)
        x = torch.stack([col[n][:, block][keep] for n in POSITIONS], -1)
        x = torch.cat([x, torch.ones_like(x[:, :1])], 1)
        y = ab[keep]
        coef = torch.linalg.lstsq(x, y[:, None]).solution[:, 0]
        resid = ((x @ coef - y) ** 2).mean()
        r2 = 1 - resid / y.var(correction=0) if y.var() > 0 else torch.tensor(float("nan"))
        moves = tuple(float((bb[ob] == i).double().mean()) for i in range(3))
        out.append(
            Play(
                ret=float(rb.sum(0).mean()),
                won=float((rb > 0).sum(0).double().mean()),
                lost=float((rb < 0).sum(0).double().mean()),
                moves=moves,
                r2=float(r2),
                coef=tuple(float(c) for c in coef[:-1]),
                corr_ball=_corr(y, ball[:, block][keep]),
                corr_opponent=_corr(y, opponent[:, block][keep]),
            )
        )
    return out


def _corr(u: Tensor, v: Tensor) -> float:
    if u.std() == 0 or v.std() == 0:
        return float("nan")
    return float(torch.corrcoef(torch.stack([u, v]))[0, 1])


def ram_experiment(*overrides: str) -> Any:
    """The ALE Pong experiment on the RAM (the references' task settings: the defaults, then
    ``overrides``); built only, so its output dir is never written."""
    out = f"paths.output_dir={tempfile.gettempdir()}"
    base = ["task=ale_pong", "features=driving_force", "device=cpu", *overrides, out]
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return build(compose("config", overrides=base))


def row(label: str, p: Play) -> str:
    moves = " / ".join(f"{m:.2f}" for m in p.moves)
    coef = ", ".join(f"{c:+.3f}" for c in p.coef)
    return (
        f"| {label} | {p.ret:+.2f} | {p.won:.2f} | {p.lost:.2f} | {moves} | {p.r2:.3f} | "
        f"{coef} | {p.corr_ball:+.3f} | {p.corr_opponent:+.3f} |"
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("runs", nargs="*", type=Path, help="train.py run directories (task=ale_pong)")
    ap.add_argument("--episodes", type=int, default=30, help="fitness episodes per policy")
    ap.add_argument("--seed", type=int, default=321, help="the env seed of every policy")
    ap.add_argument("--no-references", action="store_true", help="skip the RAM references")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        sys.exit(f"results_ale_play: --episodes must be >= 1, got {args.episodes}")
    # every run checked before the long work
    loaded = [(run, *checked_run(run, "results_ale_play")) for run in args.runs]
    torch.set_num_threads(1)
    head = (
        "| policy | return | won | lost | down / no-op / up | R^2 on RAM | coef (bx, by, py, oy) "
    )
    print(head + "| corr ball tracker | corr opponent follower |\n" + "|---" * 9 + "|")
    if not args.no_references:
        exp = ram_experiment()
        params = torch.stack([reference_params(w) for w in REFERENCES.values()])
        rec = play(exp, None, params, args.episodes, "driving_force", args.seed)
        for name, p in zip(REFERENCES, summary(rec, len(REFERENCES)), strict=True):
            print(row(name, p), flush=True)
    for run, exp, ckpt in loaded:
        features, center = final_policies(exp, ckpt)
        rec = play(exp, features, center, args.episodes, feature_source(exp), args.seed)
        for i, p in enumerate(summary(rec, center.shape[0])):
            print(row(f"{run.name} ({exp.features.name}), run {i}", p), flush=True)
    print(
        "return, won, lost: per fitness episode; the moves: shares of the steps; the fit, "
        "coefficients (actions per pixel) and correlations: steps with the ball in play"
    )


if __name__ == "__main__":
    main()

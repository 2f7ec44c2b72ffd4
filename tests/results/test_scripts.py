"""The results scripts measure what train.py measures: they compose its config and call its
phases (benchmarks/results_sfa_tables.py, benchmarks/results_ceiling.py)."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from torch_sfa.experiment.sfa_phase import run_sfa_phase

from .pipeline import experiment

ROOT = Path(__file__).resolve().parents[2]
TINY = ["features.stack.layers=2", "features.stack.out_features=16"]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def test_sfa_tables_print_the_sfa_phase_of_train_py(tmp_path, capsys, threads):
    args = ["--task", "pong", "--sizes", "5", "--envs", "4", "--steps", "150"]
    args += ["--test-steps", "50", "--seed", "3", "--threads", "1", "--out", str(tmp_path), *TINY]
    _script("results_sfa_tables").main(args)
    out = capsys.readouterr().out
    exp = experiment(
        "task=pong", "task.image_size=5", "collect.envs=4", "collect.frames=600",
        "analysis.frames=200", "seed=3", "logging.progress=false", *TINY,
    )  # fmt: skip
    _, analysis = run_sfa_phase(exp)
    want = " ".join(f"{n}={abs(c['corr']):.3f}" for n, c in analysis.correlation.items())
    assert f"5x5: {want}" in out
    assert "| ball_x | " in out and "(0.866)" in out  # the thesis's 5x5 value, table 4.1
    assert f"| 5x5 | 25/25 | {analysis.eta_input_min:.2f} |" in out
    assert (tmp_path / "eta_pong_5x5.png").is_file() and (
        tmp_path / "eta_heatmap_pong.png"
    ).is_file()


def test_sfa_tables_refuse_a_bad_override_naming_its_key(capsys):
    with pytest.raises(SystemExit, match="task.walk.aim_prob"):
        _script("results_sfa_tables").main(["--task", "cartpole", "--aim-prob", "1.5"])


def test_ceiling_reads_a_train_py_run(tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, "train.py", "experiment=smoke", "task.image_size=5", *TINY]
    cmd += ["logging.figures=false", f"hydra.run.dir={run}", f"paths.outputs={tmp_path}"]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    script = [sys.executable, "benchmarks/results_ceiling.py", str(run), "--episodes", "8"]
    out = subprocess.run(script, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    assert "linear imitation of the tracker: R^2" in out and "the run's search" in out


def test_ceiling_tracker_on_ale_pong_moves_the_paddle_to_the_ball_in_play():
    """ALE Pong's tracker: up (positive) when the ball is above the paddle's middle (a
    smaller RAM y), zero where it is level, and defined only where the ball is in play."""
    from torch_sfa.envs.ale_pong import DRIVING_FORCE_NAMES, PADDLE_TO_BALL

    module = _script("results_ceiling")
    #   ball_x, ball_y, paddle_y, opponent_y, in play
    df = torch.tensor(
        [
            [100.0, 100.0 + PADDLE_TO_BALL, 100.0, 50.0, 1.0],  # level: no move
            [100.0, 80.0, 100.0, 50.0, 1.0],  # ball 27 pixels higher: up
            [100.0, 150.0, 100.0, 50.0, 1.0],  # ball lower: down
            [0.0, 0.0, 100.0, 50.0, 0.0],  # out of play
        ]
    )
    target, rows = module.tracker("ale_pong", None, DRIVING_FORCE_NAMES, df)
    assert rows.tolist() == [True, True, True, False]
    assert target[0] == 0 and target[1] > 1 and target[2] < -1
    with pytest.raises(module.ConfigError, match="task.name"):
        module.tracker("cartpole", None, ("theta", "omega", "x", "v"), df[:, :4])


def test_ceiling_imitates_the_best_policy_of_a_driving_force_run(tmp_path):
    """--imitate: the target is a driving-force run's best policy; imitating it with its own
    features is exact (R^2 1) and plays as the teacher does."""

    def train(name: str, *extra: str) -> Path:
        cmd = [sys.executable, "train.py", "experiment=smoke", "task.image_size=5", *extra]
        cmd += ["logging.figures=false", f"hydra.run.dir={tmp_path / name}"]
        subprocess.run([*cmd, f"paths.outputs={tmp_path}"], cwd=ROOT, check=True)
        return tmp_path / name

    teacher = train("teacher", "features=driving_force", "rl.episodes=12")
    student = train("student", *TINY)
    script = [sys.executable, "benchmarks/results_ceiling.py", str(teacher), str(student)]
    script += ["--imitate", str(teacher), "--episodes", "16"]
    out = subprocess.run(script, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    own, other = out.strip().splitlines()
    assert f"linear imitation of the best policy of {teacher}: R^2 1.000" in own
    played, teacher_played = (float(own.split(t)[1].split()[0]) for t in ("reward ", "policy: "))
    assert played == pytest.approx(teacher_played, abs=1e-6)
    assert other.startswith(f"{student} (sfa k=") and "the teacher's policy" in other
    wrong = subprocess.run(
        [*script[:-4], "--imitate", str(student)], cwd=ROOT, text=True, capture_output=True
    )
    assert wrong.returncode != 0 and "must be a driving-force run" in wrong.stderr


def test_ceiling_imitates_on_cartpole_with_temporal_features(tmp_path):
    """--imitate on cart-pole (the tracker is Pong's, the imitation any task's): a run on
    the state and its differences imitating itself is exact and plays as the teacher."""
    run = tmp_path / "teacher"
    cmd = [sys.executable, "train.py", "task=cartpole", "experiment=smoke"]
    cmd += ["features=driving_force", "features.deltas=true", "collect.frames=400"]
    cmd += ["analysis.frames=200", "rl.episodes=12", "logging.figures=false"]
    cmd += [f"hydra.run.dir={run}", f"paths.outputs={tmp_path}"]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    script = [sys.executable, "benchmarks/results_ceiling.py", str(run), "--episodes", "8"]
    out = subprocess.run(
        [*script, "--imitate", str(run)], cwd=ROOT, check=True, capture_output=True, text=True
    ).stdout
    assert f"(driving_force k=8): linear imitation of the best policy of {run}: R^2 1.000" in out
    played, teacher_played = (float(out.split(t)[1].split()[0]) for t in ("reward ", "policy: "))
    assert played == pytest.approx(teacher_played, abs=1e-6)
    tracker = subprocess.run(script, cwd=ROOT, capture_output=True, text=True)
    assert tracker.returncode != 0 and "the tracker ceiling is defined for Pong" in tracker.stderr


def test_results_hsfa_prints_what_train_py_wrote(tmp_path):
    """results_hsfa.py runs train.py per size (its own process, peak RSS from wait4) and
    prints the job's metrics.json."""
    cmd = [sys.executable, "benchmarks/results_hsfa.py", "--sizes", "12", "--out", str(tmp_path)]
    cmd += ["--", "experiment=smoke", "features.stack.field=4", "features.stack.stride=2"]
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    run = tmp_path / "hsfa_12x12_seed0"
    metrics = json.loads((run / "metrics.json").read_text())
    row = next(line for line in out.splitlines() if line.startswith("| 12x12 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == f"{metrics['fit_seconds']:.1f}"
    assert cells[4] == f"{metrics['sfa_seconds']:.0f}"
    assert 0 < float(cells[6]) < 8  # peak RSS of the job, GB
    assert cells[7] == f"{abs(metrics['correlation']['ball_x']['corr']):.3f}"


def test_fig4_9_prints_the_runs_spread_and_restarts(tmp_path):
    """results_fig4_9.py on a train.py run with FEM restarts (a target no run reaches):
    the optimizer cell names the rule and the spread line counts the restarted runs."""
    run = tmp_path / "run"
    cmd = [sys.executable, "train.py", "experiment=smoke", "task.image_size=5", *TINY]
    cmd += ["optimizer.window=2", "optimizer.restart_after=3", "optimizer.restart_below=1000"]
    cmd += ["logging.figures=false", f"hydra.run.dir={run}", f"paths.outputs={tmp_path}"]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    restarts = json.loads((run / "metrics.json").read_text())["run_restarts"]
    assert restarts == [2, 2]  # popsize 3, 2 generations: a check and a restart each
    script = [sys.executable, "benchmarks/results_fig4_9.py", str(run), "--out", str(tmp_path)]
    out = subprocess.run(script, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    assert "restart below 1000.0 after 3" in out
    assert "2 runs restarted (4 restarts), their last500" in out

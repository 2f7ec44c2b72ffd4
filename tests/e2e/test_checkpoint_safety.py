"""Checkpoints as an adversary and a scheduler see them: planted and broken files, size, two
runs in one dir, SIGTERM, and TensorBoard after a resume in the same dir."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from torch_sfa.errors import ConfigError
from torch_sfa.experiment import checkpoint, run, run_dir

from .conftest import ROOT, TINY


class _Exploit:
    """Unpickling this runs code: it writes a marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.write_text, (self.marker, "pwned"))


def _plant(path: Path, marker: Path, config: dict | None = None) -> None:
    """A malicious checkpoint.pt (a real torch.save zip holding the exploit) and, when a
    config is given, a sidecar that matches it, as an attacker would write."""
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"version": checkpoint.VERSION, "config": _Exploit(marker)}, path)
    if config is not None:
        sidecar = {"version": checkpoint.VERSION, "config": config, "generation": 0}
        (path.parent / checkpoint.SIDECAR).write_text(json.dumps(sidecar))


def test_a_planted_checkpoint_never_runs_code(tiny, tmp_path):
    marker = tmp_path / "marker"
    cfg = tiny(name="job")
    # Under paths.outputs, with no sidecar (never opened) and with a matching sidecar
    # (opened with weights_only=True, which refuses it).
    _plant(tmp_path / "elsewhere" / "checkpoint.pt", marker)
    with pytest.warns(UserWarning, match="no matching checkpoint"):
        metrics = run(tiny("resume=true", name="fresh"))
    assert "final_reward" in metrics and not marker.exists()

    from torch_sfa.experiment import build

    config = build(cfg).config
    _plant(tmp_path / "lure" / "checkpoint.pt", marker, config)
    future = time.time() + 60  # the newest matching sidecar: the one resume=true tries first
    os.utime(tmp_path / "lure" / checkpoint.SIDECAR, (future, future))
    with pytest.raises(ConfigError, match=r"^resume=.*lure.*resume=false"):
        run(tiny("resume=true", name="victim"))
    assert not marker.exists()


def test_a_received_checkpoint_path_never_runs_code(tiny, tmp_path):
    marker = tmp_path / "marker"
    sent = tmp_path / "sent" / "checkpoint.pt"
    _plant(sent, marker)
    with pytest.raises(ConfigError, match="cannot be read as a torch_sfa checkpoint"):
        run(tiny(f"resume={sent}"))
    assert not marker.exists()


@pytest.mark.parametrize(
    "content",
    [b"", b"garbage, not a checkpoint", "truncated", "foreign", "old"],
    ids=["empty", "garbage", "truncated", "foreign", "old_version"],
)
def test_a_broken_checkpoint_gets_one_clear_error(tiny, tmp_path, content):
    path = tmp_path / "broken" / "checkpoint.pt"
    path.parent.mkdir()
    if content == "truncated":
        torch.save({"version": checkpoint.VERSION, "x": torch.zeros(1000)}, path)
        path.write_bytes(path.read_bytes()[:700])
    elif content == "foreign":
        torch.save({"state_dict": {"w": torch.zeros(3)}}, path)  # someone else's model
    elif content == "old":
        torch.save({"version": 1, "config": {}}, path)
    else:
        path.write_bytes(content)
    with pytest.raises(ConfigError) as err:
        run(tiny(f"resume={path}"))
    msg = str(err.value)
    assert msg.startswith("resume=") and str(path) in msg and "resume=false" in msg, msg


def test_pickle_only_payloads_are_refused_by_load(tmp_path):
    """load() uses weights_only=True: a plain pickle of an object is not a checkpoint."""
    path = tmp_path / "checkpoint.pt"
    path.write_bytes(pickle.dumps({"version": checkpoint.VERSION}, protocol=2))
    with pytest.raises(ConfigError, match="cannot be read"):
        checkpoint.load(path)


def test_checkpoint_size_does_not_grow_with_the_training_frames(tiny):
    sizes = []
    for frames in (400, 4000):
        cfg = tiny(f"collect.frames={frames}", "rl.episodes=3", name=f"f{frames}")
        run(cfg)
        sizes.append((Path(cfg.paths.output_dir) / "checkpoint.pt").stat().st_size)
    # 10x the frames (3.6 MB more of float32 training data) change the file by a few bytes
    assert abs(sizes[1] - sizes[0]) < 2000, sizes


def test_a_second_run_in_a_dir_in_use_is_refused(tiny, tmp_path):
    cfg = tiny(name="busy")
    out = Path(cfg.paths.output_dir)
    with run_dir.locked(out):  # another run holds the dir
        t0 = time.perf_counter()
        with pytest.raises(ConfigError, match=r"^hydra\.run\.dir=.*in use by a running job"):
            run(cfg)
        assert time.perf_counter() - t0 < 5
        assert not (out / "checkpoint.pt").exists()
    assert "final_reward" in run(cfg)  # released: the dir is usable again


def test_checkpoint_temp_files_are_unique_and_cleaned(tmp_path, monkeypatch):
    seen = []
    real_save = torch.save

    def spy(obj, f, *args, **kwargs):
        seen.append(str(f))
        return real_save(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", spy)
    payload = {"config": {}, "pipeline": {}, "analysis": {}, "rl": {"history": {"generation": 0}}}
    for _ in range(2):
        checkpoint.save(tmp_path, payload)
    assert len(set(seen)) == 2 and all(Path(p).name != "checkpoint.pt.tmp" for p in seen)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.json", "checkpoint.pt"]


_SIGTERM_SCRIPT = """
import os, signal, sys
from torch_sfa.experiment.rl_phase import RlPhase
from torch_sfa.experiment import run
sys.path.insert(0, {tests!r})
from e2e.conftest import tiny_cfg
from pathlib import Path

real_step = RlPhase.step
def step(self):
    if self.history.generation == 2:  # preempted in the middle of the third generation
        os.kill(os.getpid(), signal.SIGTERM)
    return real_step(self)
RlPhase.step = step
run(tiny_cfg(Path({out!r}), "rl.episodes=12", "rl.checkpoint_every=100"))
"""


def test_sigterm_saves_the_last_generation_and_resume_matches(tiny, tmp_path):
    """A preemption (SIGTERM, as Slurm sends it) loses at most the generation in progress:
    the real signal, delivered to a real process, ends in a checkpoint of generation 2."""
    out = tmp_path / "preempted"
    script = _SIGTERM_SCRIPT.format(tests=str(ROOT / "tests"), out=str(out))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode != 0 and "SIGTERM" in proc.stderr, proc.stderr[-2000:]
    ckpt = checkpoint.load(out / "checkpoint.pt")
    assert ckpt["rl"]["history"]["generation"] == 2  # checkpoint_every=100: only the signal
    full = run(tiny("rl.episodes=12", name="full"))
    from .conftest import tiny_cfg

    resumed = run(tiny_cfg(out, "rl.episodes=12", "resume=true"))
    for key in ("final_reward", "reward_curve", "episodes", "env_steps"):
        assert resumed[key] == full[key], key


def test_train_py_on_sigterm_checkpoints_and_exits(tmp_path):
    """train.py, sent SIGTERM after its SFA phase, leaves a loadable checkpoint."""
    out = tmp_path / "job"
    args = [*TINY, "rl.episodes=3000", "rl.runs=2", f"hydra.run.dir={out}"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "train.py"), *args],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not (out / checkpoint.SIDECAR).exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert (out / checkpoint.SIDECAR).exists(), proc.communicate(timeout=30)
    time.sleep(1.0)  # a few generations
    proc.send_signal(signal.SIGTERM)
    stdout, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]  # what a scheduler expects
    assert "preempted: checkpoint saved" in stdout
    ckpt = checkpoint.load(out / "checkpoint.pt")
    sidecar = json.loads((out / checkpoint.SIDECAR).read_text())
    assert sidecar["generation"] == ckpt["rl"]["history"]["generation"] >= 1


def _scalars(out: Path, tag: str) -> list[tuple[int, float]]:
    acc = EventAccumulator(str(out), size_guidance={"scalars": 0})
    acc.Reload()
    return [(e.step, e.value) for e in acc.Scalars(tag)]


def test_resume_in_the_same_dir_writes_no_duplicate_points(tiny):
    full_cfg = tiny("rl.episodes=12", name="full")
    run(full_cfg)
    part = tiny("rl.episodes=12", "rl.stop_after_episodes=6", name="part")
    run(part)
    run(tiny("rl.episodes=12", "resume=true", name="part"))
    out, ref = Path(part.paths.output_dir), Path(full_cfg.paths.output_dir)
    for tag in ("charts/episodic_return", "optimizer/step_size", "sfa/eta"):
        got = _scalars(out, tag)
        steps = [s for s, _ in got]
        assert len(steps) == len(set(steps)), (tag, steps)
        assert got == _scalars(ref, tag), tag


def test_resume_after_a_crash_hides_the_points_after_the_checkpoint(tiny, monkeypatch):
    """Points logged after the last checkpoint (then a crash) are purged on resume."""
    from torch_sfa.experiment.rl_phase import RlPhase

    full_cfg = tiny("rl.episodes=12", name="full")
    run(full_cfg)
    real_step = RlPhase.step

    def crash(self):
        if self.history.generation == 3:
            raise RuntimeError("node died")
        return real_step(self)

    monkeypatch.setattr(RlPhase, "step", crash)
    part = tiny("rl.episodes=12", "rl.checkpoint_every=2", name="part")
    with pytest.raises(RuntimeError, match="node died"):
        run(part)  # generation 3 was logged, the checkpoint holds 2
    monkeypatch.setattr(RlPhase, "step", real_step)
    run(tiny("rl.episodes=12", "resume=true", name="part"))
    out, ref = Path(part.paths.output_dir), Path(full_cfg.paths.output_dir)
    got = _scalars(out, "charts/episodic_return")
    assert [s for s, _ in got] == list(range(1, 13))
    assert got == _scalars(ref, "charts/episodic_return")

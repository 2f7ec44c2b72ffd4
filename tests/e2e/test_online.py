"""Online features and a drifting task through the experiment (issue 16): config checks,
the drift's timing, learning vs measuring only, TensorBoard, resume."""

from __future__ import annotations

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from torch_sfa.errors import ConfigError
from torch_sfa.experiment import build, run
from torch_sfa.experiment.rl_phase import RlPhase
from torch_sfa.experiment.sfa_phase import run_sfa_phase
from torch_sfa.online import online_layers

#: a tiny online run: 3 generations of 2 x 3 episodes, a camera shift from episode 3 on
ONLINE = (
    "features=sfa_online",
    "features.stack.solve_every=64",
    "features.stack.window=64",
    "online.frames=160",
    "online.envs=4",
    "task.drift.at_episode=3",
    "task.drift.camera_x=1",
    "rl.episodes=9",
)


def test_drift_changes_the_world_from_its_episode_on(tiny):
    exp = build(tiny(*ONLINE))
    assert exp.task.drift.at_episode == 3 and exp.task.drift.params.camera_x == 1
    features, _ = run_sfa_phase(exp)
    env = exp.task.make_env(exp.rl.runs * exp.rl.episodes_per_generation, exp.device, 0)
    phase = RlPhase(features, env, exp.optimizer, exp.rl, seed=0, drift=exp.task.drift)
    seen = []
    for _ in range(3):
        phase.step()
        seen.append(phase.env.params.camera_x)
    assert seen == [0, 1, 1]  # generation 0 plays episodes 1-3, the drift starts at 3 done


@pytest.mark.parametrize("schedule", ["sweep", "swap"])
def test_online_run_learns_logs_and_resumes_exactly(tiny, tmp_path, schedule):
    online = (*ONLINE, f"online.schedule={schedule}")
    full = run(tiny(*online, name="full"))
    corr = full["online_corr"]
    assert set(corr) == {"ball_x", "ball_y", "dir_x", "dir_y", "paddle_y"}
    assert all(len(v) == 3 and all(0 <= x <= 1 for x in v) for v in corr.values())
    events = EventAccumulator(str(tmp_path / "full")).Reload()
    steps = [e.step for e in events.Scalars("online/corr/ball_y")]
    assert steps == [0, 3, 6]
    stopped = run(tiny(*online, "rl.stop_after_episodes=3", name="part"))
    assert stopped["interrupted"]
    resumed = run(tiny(*online, "resume=true", name="part"))
    assert resumed["online_corr"] == corr
    assert resumed["reward_curve"] == full["reward_curve"]
    saved = torch.load(tmp_path / "full" / "checkpoint.pt", weights_only=True)
    extra = [k for k in saved["pipeline"]["stack"] if k.endswith("_extra_state")]
    assert extra and all(saved["pipeline"]["stack"][k]["solves"] > 1 for k in extra)


@pytest.mark.parametrize("where", ["learner", "rollout"])
def test_ctrl_c_in_an_online_generation_resumes_exactly(tiny, monkeypatch, where):
    """Interrupted while the stack learns (rolled back) or while the generation plays
    (learned already, not again on resume): the resumed run equals the uninterrupted one."""
    import torch_sfa.experiment.online_phase as online_phase

    full = run(tiny(*ONLINE, name="full"))
    real_update, real_play = online_phase.update, RlPhase._play

    def update_then_stop(stack, *args, **kwargs):
        real_update(stack, *args, **kwargs)  # the stack changed, then Ctrl-C
        raise KeyboardInterrupt

    def stop_playing(self, g):
        raise KeyboardInterrupt

    if where == "learner":
        calls = iter(range(100))

        def patched(stack, *args, **kwargs):
            if next(calls) == 1:
                return update_then_stop(stack, *args, **kwargs)
            return real_update(stack, *args, **kwargs)

        monkeypatch.setattr(online_phase, "update", patched)
    else:
        monkeypatch.setattr(
            RlPhase,
            "_play",
            lambda self, g: stop_playing(self, g) if g == 1 else real_play(self, g),
        )
    with pytest.raises(KeyboardInterrupt):
        run(tiny(*ONLINE, name="part"))
    monkeypatch.undo()
    resumed = run(tiny(*ONLINE, "resume=true", name="part"))
    assert resumed["online_corr"] == full["online_corr"]
    assert resumed["reward_curve"] == full["reward_curve"]


def test_a_frozen_stack_is_only_measured(tiny, monkeypatch):
    import torch_sfa.experiment.online_phase as online_phase

    def no_update(*args, **kwargs):
        raise AssertionError("a stack without OnlineSFA layers must not be updated")

    monkeypatch.setattr(online_phase, "update", no_update)
    metrics = run(tiny("online.frames=160", "online.envs=4", "rl.episodes=6"))
    assert len(metrics["online_corr"]["paddle_y"]) == 2


def test_online_stack_fits_like_sfa_without_online_frames(tiny):
    sfa = run(tiny(name="sfa"))
    online = run(tiny("features=sfa_online", name="online"))
    assert online["correlation"] == sfa["correlation"]
    assert "online_corr" not in online
    exp = build(tiny("features=sfa_online"))
    assert len(online_layers(exp.features.stack(0))) == 2


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["task.drift.camera_x=1"], "task.drift.camera_x"),
        (["task.drift.at_episode=5"], "task.drift.at_episode"),
        (["task.drift.at_episode=-1", "task.drift.camera_x=1"], "task.drift.at_episode"),
        (["task.drift.at_episode=5", "task.drift.camera_x=99"], "task.drift.camera_x"),
        (["task.drift.at_episode=5", "task.drift.court_brightness=2.0"], "task.drift.court_brightness"),  # noqa: E501
        (["online.frames=-1"], "online.frames"),
        (["online.frames=4", "online.envs=4"], "online.frames"),
        (["features=sfa_online", "features.stack.half_life=0"], "features.stack.half_life"),
        (["features=sfa_online", "features.stack.solve_every=0"], "features.stack.solve_every"),
    ],
)  # fmt: skip
def test_bad_online_settings_name_the_key(tiny, overrides, key):
    with pytest.raises(ConfigError) as err:
        build(tiny(*overrides))
    assert err.value.key == key


def test_only_torch_tasks_drift(tiny):
    pytest.importorskip("ale_py", reason="the atari extra (ale-py) is not installed")
    with pytest.raises(ConfigError) as err:
        build(tiny("task=ale_pong", "task.drift.at_episode=5", "task.drift.image_size=20"))
    assert err.value.key == "task.name"


def test_incsfa_features_compose_learn_and_resume(tiny, tmp_path):
    """features=sfa_incsfa: the thesis stack of IncSFA layers, fitted in the SFA phase, then
    learning from every online walk; a stopped run resumes to the same figures."""
    incsfa = ("features=sfa_incsfa", "features.stack.half_life=1000", *ONLINE[3:])
    exp = build(tiny(*incsfa))
    layers = online_layers(exp.features.stack(0))
    assert len(layers) == 2 and all(type(m).__name__ == "IncSFA" for m in layers)
    full = run(tiny(*incsfa, name="full"))
    assert all(len(v) == 3 and all(0 <= x <= 1 for x in v) for v in full["online_corr"].values())
    saved = torch.load(tmp_path / "full" / "checkpoint.pt", weights_only=True)
    extra = [k for k in saved["pipeline"]["stack"] if k.endswith("_extra_state")]
    assert extra and all(saved["pipeline"]["stack"][k]["solves"] == 4 for k in extra)  # fit + 3
    stopped = run(tiny(*incsfa, "rl.stop_after_episodes=3", name="part"))
    assert stopped["interrupted"]
    resumed = run(tiny(*incsfa, "resume=true", name="part"))
    assert resumed["online_corr"] == full["online_corr"]
    assert resumed["reward_curve"] == full["reward_curve"]


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("features.stack.kind=other", "features.stack.kind"),
        ("features.stack.whiten_dim=8", "features.stack.whiten_dim"),
        ("features.stack.window=64", "features.stack.window"),
    ],
)
def test_bad_incsfa_settings_name_the_key(tiny, override, key):
    with pytest.raises(ConfigError) as err:
        build(tiny("features=sfa_incsfa", override))
    assert err.value.key == key

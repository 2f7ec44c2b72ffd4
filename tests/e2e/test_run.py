"""Tiny in-process runs: the outputs, the TensorBoard tags, and resume after a stop."""

from __future__ import annotations

import json
import math

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from torch_sfa.experiment import run

#: Metrics that must agree between an interrupted-and-resumed run and an uninterrupted one.
SAME = (
    "final_reward",
    "last10_reward",
    "best_reward",
    "best_episode_reward",
    "correlation",
    "eta_features",
    "eta_driving_force",
    "k",
    "selected_features",
    "episodes",
    "env_steps",
)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """One tiny run shared by the output tests (figures on: they are part of the outputs)."""
    from .conftest import tiny_cfg

    out = tmp_path_factory.mktemp("run") / "job"
    metrics = run(tiny_cfg(out, "logging.figures=true"))
    return out, metrics


def test_outputs_exist(finished):
    out, metrics = finished
    for name in ("metrics.json", "checkpoint.pt", "reward_curve.png", "eta.png"):
        assert (out / name).is_file(), name
    assert list(out.glob("events.out.tfevents.*"))
    saved = json.loads((out / "metrics.json").read_text())
    for key in (
        "final_reward",
        "last10_reward",
        "best_reward",
        "correlation",
        "eta_features",
        "eta_driving_force",
        "fit_seconds",
        "sfa_seconds",
        "frames_collected",
        "rl_seconds",
        "env_steps_per_s",
    ):
        assert key in saved, key
    assert saved["sfa_seconds"] >= saved["fit_seconds"] > 0
    assert saved["final_reward"] == pytest.approx(metrics["final_reward"])
    assert set(saved["correlation"]) == {"ball_x", "ball_y", "dir_x", "dir_y", "paddle_y"}
    for c in saved["correlation"].values():
        assert isinstance(c["feature"], int) and -1 <= c["corr"] <= 1
    assert saved["episodes"] == 6 and saved["runs"] == 2
    for key in ("reward_curve", "reward_curve_std"):  # one float per episode (rl.episodes)
        assert key in saved and len(saved[key]) == 6, key
        assert all(isinstance(v, float) and math.isfinite(v) for v in saved[key]), key
    assert len(saved["run_last500_reward"]) == 2
    assert saved["reward_curve"][-1] == pytest.approx(saved["final_reward"])
    assert all(math.isfinite(e) for e in saved["eta_features"])


def test_checkpoint_contents(finished):
    out, _ = finished
    ckpt = torch.load(out / "checkpoint.pt", weights_only=True)  # tensors and plain values only
    assert ckpt["config"]["task"]["image_size"] == 5
    assert ckpt["pipeline"]["stack"] and ckpt["pipeline"]["index"].numel() == 8
    assert ckpt["rl"]["history"]["generation"] == 2 and "optimizer" in ckpt["rl"]
    assert len(ckpt["rl"]["history"]["returns"]) == 2 and "torch" in ckpt["rng"]
    sidecar = json.loads((out / "checkpoint.json").read_text())
    assert sidecar["generation"] == 2 and sidecar["config"] == ckpt["config"]
    assert not list(out.glob("*.tmp")) and not list(out.glob(".*.tmp"))


def test_tensorboard_tags(finished):
    out, _ = finished
    acc = EventAccumulator(str(out), size_guidance={"tensors": 0, "scalars": 0, "images": 0})
    acc.Reload()
    tags = acc.Tags()
    for tag in (
        "charts/episodic_return",
        "charts/episodic_return_min",
        "charts/episodic_return_max",
        "charts/SPS",
        "optimizer/step_size",
        "optimizer/cov_trace",
        "sfa/eta",
    ):
        assert tag in tags["scalars"], tag
    assert not any(t.startswith("fem/") for t in tags["scalars"])
    assert [e.step for e in acc.Scalars("charts/episodic_return")] == [1, 2, 3, 4, 5, 6]
    assert len(acc.Scalars("sfa/eta")) == 16  # one per output feature
    assert {"env/frames", "sfa/slowness_heatmap"} <= set(tags["images"])
    assert {"config/text_summary", "correlation/text_summary"} <= set(tags["tensors"])
    assert "hparams" in acc.PluginTagToContent("hparams") or any(
        "hparams" in t for t in acc.PluginTagToContent("hparams")
    )


def _stop_and_resume(tiny, **resume_from):
    """Run 12 episodes in one go, and stopped after 6 then resumed; return both metrics."""
    base = ("rl.episodes=12",)
    full = run(tiny(*base, name="full"))
    stopped = run(tiny(*base, "rl.stop_after_episodes=6", name="part"))
    assert stopped["interrupted"] and stopped["episodes_done"] == 6
    return full, stopped


def test_resume_gives_the_uninterrupted_result(tiny, tmp_path, monkeypatch):
    full, _ = _stop_and_resume(tiny)
    assert not (tmp_path / "part" / "metrics.json").exists()

    import torch_sfa.experiment.runner as runner

    def no_refit(*args, **kwargs):
        raise AssertionError("a resumed run must reload the pipeline, not refit it")

    monkeypatch.setattr(runner, "run_sfa_phase", no_refit)
    resumed = run(tiny("rl.episodes=12", "resume=true", name="part"))
    for key in SAME:
        assert resumed[key] == full[key], key
    ckpt = torch.load(tmp_path / "part" / "checkpoint.pt", weights_only=True)
    assert ckpt["rl"]["history"]["generation"] == 4


def test_resume_finds_the_checkpoint_of_a_matching_run(tiny, tmp_path, monkeypatch):
    full, _ = _stop_and_resume(tiny)
    # A new job dir (as a fresh Hydra run would get) finds the stopped run by its config.
    resumed = run(tiny("rl.episodes=12", "resume=true", name="again"))
    for key in SAME:
        assert resumed[key] == full[key], key
    # An explicit path works too; a different config is refused, naming the key.
    other = run(tiny("rl.episodes=12", f"resume={tmp_path / 'part'}", name="explicit"))
    assert other["final_reward"] == full["final_reward"]
    from torch_sfa.errors import ConfigError

    with pytest.raises(ConfigError, match="collect.frames"):
        run(tiny("rl.episodes=12", "collect.frames=800", f"resume={tmp_path / 'part'}"))


def test_driving_force_features_are_standardized(tiny):
    metrics = run(tiny("features=driving_force_noise"))
    assert metrics["k"] == 5 and metrics["num_features"] == 5
    assert all(abs(c["corr"]) > 0.99 for c in metrics["correlation"].values())


def test_ctrl_c_checkpoints_and_resume_matches(tiny, monkeypatch):
    from torch_sfa.experiment.rl_phase import RlPhase

    full = run(tiny("rl.episodes=9", name="full"))
    real_step = RlPhase.step

    def interrupted(self):
        if self.history.generation == 2:
            raise KeyboardInterrupt
        return real_step(self)

    monkeypatch.setattr(RlPhase, "step", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(tiny("rl.episodes=9", "rl.checkpoint_every=100", name="part"))
    monkeypatch.setattr(RlPhase, "step", real_step)
    resumed = run(tiny("rl.episodes=9", "resume=true", name="part"))
    for key in SAME:
        assert resumed[key] == full[key], key


def test_an_interruption_inside_a_rollout_resumes_exactly(tiny, monkeypatch):
    """SIGTERM lands mid-rollout, after the optimizer's ask advanced its generator: the
    checkpoint then written must hold the state before that generation (it did not, and a
    resumed 100-run job went its own way from the interrupted generation on)."""
    import torch_sfa.rl

    extra = ("rl.episodes=12", "rl.checkpoint_every=100")
    full = run(tiny(*extra, name="full"))
    real_rollout, calls = torch_sfa.rl.rollout, []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:  # inside generation 2, its samples drawn
            raise KeyboardInterrupt
        return real_rollout(*args, **kwargs)

    monkeypatch.setattr(torch_sfa.rl, "rollout", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(tiny(*extra, name="part"))
    monkeypatch.setattr(torch_sfa.rl, "rollout", real_rollout)
    saved = torch.load(
        tiny(*extra, name="part").paths.output_dir + "/checkpoint.pt", weights_only=True
    )
    assert saved["rl"]["history"]["generation"] == 2
    resumed = run(tiny(*extra, "resume=true", name="part"))
    for key in (*SAME, "run_last500_reward", "run_restarts"):
        assert resumed[key] == full[key], key


def test_episodes_per_sample_plays_each_vector_several_times(tiny, monkeypatch):
    """rl.episodes_per_sample=2: each sampled vector plays 2 episodes side by side, the
    optimizer is told their mean, and rl.episodes / the reward curve count every episode."""
    import torch_sfa.rl as rl
    from torch_sfa.optim.base import SearchOptimizer

    played, told = [], []
    real_rollout, real_tell = rl.rollout, SearchOptimizer.tell

    def spy_rollout(env, features, params, *args, **kwargs):
        result = real_rollout(env, features, params, *args, **kwargs)
        played.append((params.clone(), result.returns.clone()))
        return result

    def spy_tell(self, samples, fitness):
        told.append((samples.clone(), fitness.clone()))
        return real_tell(self, samples, fitness)

    monkeypatch.setattr(rl, "rollout", spy_rollout)
    monkeypatch.setattr(SearchOptimizer, "tell", spy_tell)
    metrics = run(tiny("rl.episodes_per_sample=2", "rl.episodes=12"))  # popsize 3: 2 gens
    assert metrics["episodes"] == 12 and len(metrics["reward_curve"]) == 12
    assert len(played) == len(told) == 2
    for (params, returns), (samples, fitness) in zip(played, told, strict=True):
        runs, popsize, _ = samples.shape
        assert params.shape[1] == 2 * popsize
        torch.testing.assert_close(params[:, 0::2], samples)
        torch.testing.assert_close(params[:, 1::2], samples)
        mean = returns.to(fitness.dtype).view(runs, popsize, 2).mean(-1)
        torch.testing.assert_close(fitness, mean)


def test_common_starts_give_a_search_one_start_per_episode_slot(tiny, monkeypatch):
    """rl.common_starts: each generation's rollout gets start groups in which env
    (run r, sample p, episode e) is group r * episodes_per_sample + e, so every sample of a
    search plays its e-th episode from the same start; off, the rollout gets none."""
    import torch_sfa.rl as rl
    from torch_sfa.experiment.rl_phase import common_start_groups
    from torch_sfa.experiment.schema import RlConfig

    expected = [0, 1, 0, 1, 0, 1, 2, 3, 2, 3, 2, 3]  # 2 runs, popsize 3, 2 episodes each
    assert common_start_groups(RlConfig(2, 12, 3, 2)).tolist() == expected
    seen, real_rollout = [], rl.rollout

    def spy_rollout(env, features, params, *args, **kwargs):
        groups = kwargs.get("start_groups")
        seen.append(None if groups is None else groups.tolist())
        if groups is not None:  # the env really starts the groups alike
            env.reset(seed=kwargs["seed"], start_groups=groups)
            force = env.driving_force.view(2, 3, 2, -1)
            assert (force == force[:, :1]).all() and not (force == force[:, :, :1]).all()
        return real_rollout(env, features, params, *args, **kwargs)

    monkeypatch.setattr(rl, "rollout", spy_rollout)
    extra = ("rl.episodes_per_sample=2", "rl.episodes=12")
    shared = run(tiny(*extra, "rl.common_starts=true"))
    assert seen == [expected, expected]
    seen.clear()
    plain = run(tiny(*extra))
    assert seen == [None, None] and shared["final_reward"] != plain["final_reward"]
    assert run(tiny(*extra, "rl.common_starts=true"))["reward_curve"] == shared["reward_curve"]


@pytest.mark.parametrize("common_starts", ["false", "true"])
def test_episodes_per_sample_resumes_exactly(tiny, common_starts):
    extra = ("rl.episodes_per_sample=2", "rl.episodes=12", f"rl.common_starts={common_starts}")
    full = run(tiny(*extra, name="full"))
    stopped = run(tiny(*extra, "rl.stop_after_episodes=6", name="part"))
    assert stopped["interrupted"] and stopped["episodes_done"] == 6
    resumed = run(tiny(*extra, "resume=true", name="part"))
    for key in SAME:
        assert resumed[key] == full[key], key


def test_restarts_are_counted_per_run_and_resume_exactly(tiny):
    """FEM restarts (an unreachable target: every search restarts at each check) are in
    metrics.json per run, and a resumed run restarts as an uninterrupted one does."""
    extra = (
        "optimizer.window=2",
        "optimizer.restart_after=2",
        "optimizer.restart_below=1000",
        "rl.episodes=12",
    )
    full = run(tiny(*extra, name="full"))
    # popsize 3 (experiment=smoke): 4 generations, each ends in a check and a restart
    assert full["run_restarts"] == [4, 4]
    stopped = run(tiny(*extra, "rl.stop_after_episodes=6", name="part"))
    assert stopped["interrupted"]
    resumed = run(tiny(*extra, "resume=true", name="part"))
    assert resumed["run_restarts"] == full["run_restarts"]
    for key in SAME:
        assert resumed[key] == full[key], key
    plain = run(tiny("rl.episodes=12", name="plain"))
    assert plain["run_restarts"] == [0, 0]

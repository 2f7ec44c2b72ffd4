"""benchmarks/results_ale_play.py: the points and the RAM fit of what a policy plays, checked
on the hand-written RAM policies, whose answers are known, on the real emulator."""

import pytest

from .test_scripts import _script


def test_references_are_read_back_from_what_they_played():
    """Each reference's value is exactly its own tracker's value on the recorded RAM (R^2 1,
    correlation 1, its coefficients): the state is paired with the action chosen on it. The
    ball tracker returns balls that a still paddle misses, and points add up to the return."""
    pytest.importorskip("ale_py", reason='needs the atari extra: pip install -e ".[atari]"')
    import torch

    play = _script("results_ale_play")
    exp = play.ram_experiment("rl.max_steps=300")
    params = torch.stack([play.reference_params(w) for w in play.REFERENCES.values()])
    rec = play.play(exp, None, params, 3, "driving_force", seed=5)
    tracker, follower, still = play.summary(rec, len(play.REFERENCES))
    for p in (tracker, follower, still):
        assert p.ret == pytest.approx(p.won - p.lost)
        assert sum(p.moves) == pytest.approx(1.0)
    assert tracker.r2 == pytest.approx(1.0) and tracker.corr_ball == pytest.approx(1.0)
    assert tracker.coef == pytest.approx((0.0, -0.1, 0.1, 0.0), abs=1e-6)
    assert follower.corr_opponent == pytest.approx(1.0)
    assert follower.coef == pytest.approx((0.0, 0.0, 0.1, -0.1), abs=1e-6)
    assert still.moves == (0.0, 1.0, 0.0) and still.won == 0 and still.lost >= 3
    assert tracker.lost < still.lost / 2


def test_bad_arguments_are_refused_before_any_play(tmp_path):
    play = _script("results_ale_play")
    with pytest.raises(SystemExit, match="--episodes must be >= 1"):
        play.main(["--episodes", "0"])
    with pytest.raises(SystemExit, match=f"results_ale_play: {tmp_path}"):
        play.main([str(tmp_path)])  # no run there
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "overrides.yaml").write_text("- task=pong\n")
    with pytest.raises(SystemExit, match="task.name='pong': must be ale_pong"):
        play.main([str(tmp_path)])

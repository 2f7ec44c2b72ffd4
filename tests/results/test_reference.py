"""``torch_sfa.experiment.thesis_reference`` agrees with the tasks and presets it describes."""

import pytest

from torch_sfa.envs.registry import TASKS
from torch_sfa.experiment import thesis_reference as ref

from .pipeline import experiment


@pytest.mark.parametrize("key", sorted(ref.CORRELATION))
def test_tables_name_every_driving_force_component_and_one_set_of_sizes(key):
    task, _ = key
    names = tuple(TASKS[task].driving_force_names)
    table = ref.CORRELATION[key]
    assert tuple(table) == names and tuple(ref.FEATURE_NR[key]) == names
    sizes = {tuple(row) for row in table.values()}
    assert len(sizes) == 1 and all(0 < v < 1 for row in table.values() for v in row.values())
    assert key in ref.TABLE


def test_sizes_are_the_tables_and_build():
    assert ref.sizes("pong") == [5, 10, 20, 50] and ref.sizes("pong", True) == [5, 10, 20]
    assert ref.sizes("cartpole") == ["30x6", "40x8", "50x10", "100x20"]
    assert set(ref.SLOWER_THAN_INPUTS) == set(ref.sizes("pong"))
    assert sorted(ref.PONG_ETA_ORDER) == sorted(TASKS["pong"].driving_force_names)
    for w, h in (s.split("x") for s in ref.sizes("cartpole")):
        assert experiment("task=cartpole", f"task.width={w}", f"task.height={h}").task.frame_shape
    assert experiment("task=pong", "task.image_size=50").task.frame_shape == (50, 50)


def test_the_thesis_preset_is_figure_4_9s_budget():
    rl = experiment("experiment=thesis").rl
    assert (rl.runs, rl.episodes) == (ref.FIG4_9_RUNS, ref.FIG4_9_EPISODES)

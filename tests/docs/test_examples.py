"""The tutorial scripts in examples/ run at small sizes and show what the guide says.

Each script has a ``main(argv)`` returning its numbers; figures go to ``tmp_path`` (the
committed ones in docs/figures/ are made by running the scripts with their defaults).
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest
import torch

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
HAVE_MPL = importlib.util.find_spec("matplotlib") is not None


def load(name: str):
    """Import examples/<name>.py as a module (its directory on sys.path for `_common`)."""
    if str(EXAMPLES) not in sys.path:
        sys.path.insert(0, str(EXAMPLES))
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def check_figure(path: Path) -> None:
    if HAVE_MPL:
        assert path.stat().st_size > 1000, path
    else:
        assert not path.exists()


def test_toy_problem_recovers_sin(tmp_path):
    fig = tmp_path / "toy.png"
    out = load("toy_sfa").main(["--steps", "1000", "--figure", str(fig)])
    assert abs(out["corr"]) > 0.99
    assert out["eta_out"] == pytest.approx(1.0, abs=0.05)  # one oscillation: sin(t) on [0, 2pi]
    assert out["eta_in_min"] > 5  # while both inputs are fast
    check_figure(fig)


def test_fit_stack_three_ways_agree(tmp_path):
    fig = tmp_path / "eta.png"
    argv = ["--envs", "8", "--steps", "500", "--image-size", "5", "--figure", str(fig)]
    out = load("fit_stack").main(argv)
    assert out["gap"] < 1e-3  # tensor, chunk list and stream fit the same stack
    assert out["eta_min"] < out["eta_pixels_min"]  # slower than any pixel
    assert out["corr_paddle_y"] > 0.8
    check_figure(fig)


def test_torch_model_head_learns_and_state_reloads():
    out = load("torch_model").main(["--envs", "8", "--steps", "400", "--epochs", "150"])
    assert out["mse"] < 0.8  # clearly better than predicting the mean (about 1)
    assert out["same"] and out["grad_norm"] > 0 and math.isnan(out["compiled_gap"])


def test_envs_collect_shapes(tmp_path):
    fig = tmp_path / "frames.png"
    out = load("envs_collect").main(["--envs", "2", "--steps", "60", "--figure", str(fig)])
    assert out["pong_frames"] == (2, 60, 400) and out["cart_frames"] == (2, 60, 500)
    assert 0 <= out["min"] and out["max"] <= 1
    check_figure(fig)


def test_black_box_optimizers_improve(tmp_path):
    fig = tmp_path / "bb.png"
    argv = ["--runs", "4", "--generations", "600", "--figure", str(fig)]
    out = load("black_box").main(argv)
    start = -load("black_box").fitness(torch.zeros(5, dtype=torch.float64))
    for name in ("FEM", "hill climber"):
        assert -out[name] < 1e-2 * float(start), name  # 100x better than the start
    check_figure(fig)


def test_hsfa_pong_finds_the_paddle(tmp_path):
    fig = tmp_path / "hsfa.png"
    argv = ["--size", "30", "--envs", "4", "--steps", "800", "--figure", str(fig)]
    out = load("hsfa_pong").main(argv)
    assert out["out_shape"] == (4, 800, 32)
    assert out["corr_paddle_y"] > 0.85 and out["corr_ball_y"] > 0.85  # held-out data
    check_figure(fig)


def test_online_drift_recovers_where_frozen_features_do_not(tmp_path):
    fig = tmp_path / "online.png"
    argv = ["--envs", "16", "--steps", "500", "--blocks", "2", "--figure", str(fig)]
    out = load("online_drift").main(argv)
    assert out["frozen"] < out["before"] - 0.2  # the camera shift breaks the fitted features
    assert out["online"] > 0.9 * out["before"]  # one sweep (2 layers x 1 block) later
    check_figure(fig)


def test_train_from_python_stops_and_resumes(tmp_path):
    out = load("train_from_python").main(["--out", str(tmp_path)])
    assert out["first"].get("interrupted") is True
    assert out["saved"]["final_reward"] == out["metrics"]["final_reward"]
    assert out["saved"]["episodes"] == 6
    assert (out["out"] / "checkpoint.pt").exists()


def test_guide_code_blocks_compile():
    """The guide's own python blocks (not the ones included from examples/) are valid Python,
    and the home page's example runs and finds the paddle."""
    import re

    docs = Path(__file__).resolve().parents[2] / "docs"
    pages = [docs / "index.md", *sorted((docs / "guide").glob("*.md"))]
    blocks = [
        (page.name, block)
        for page in pages
        for block in re.findall(r"```python\n(.*?)```", page.read_text(), re.S)
    ]
    assert len(blocks) >= 4
    for name, block in blocks:
        compile(block, name, "exec")
    namespace: dict = {}
    exec(compile(blocks[0][1], blocks[0][0], "exec"), namespace)
    assert namespace["slow"].shape == (16, 500, 32)
    assert float(namespace["corr"].abs()[-1]) > 0.9  # paddle_y


def _docstring_examples() -> list[tuple[str, str]]:
    """The fenced python examples in the docstrings of the package (the API reference's)."""
    import inspect
    import pkgutil
    import re

    import torch_sfa

    found: dict[str, str] = {}
    for info in pkgutil.walk_packages(torch_sfa.__path__, "torch_sfa."):
        if info.name.startswith("torch_sfa.envs.gym"):  # need the optional gymnasium
            continue
        module = importlib.import_module(info.name)
        objects = [module, *vars(module).values()]
        for obj in objects:
            if getattr(obj, "__module__", info.name) != info.name:
                continue  # re-exported: checked where it is defined
            for doc in [inspect.getdoc(obj) or ""]:
                for i, block in enumerate(re.findall(r"```python\n(.*?)```", doc, re.S)):
                    name = getattr(obj, "__qualname__", info.name)
                    found[f"{info.name}:{name}:{i}"] = inspect.cleandoc(block)
    return sorted(found.items())


@pytest.mark.parametrize(("where", "code"), _docstring_examples(), ids=lambda v: v[:60])
def test_docstring_examples_run(where, code):
    torch.manual_seed(0)
    exec(compile(code, where, "exec"), {})

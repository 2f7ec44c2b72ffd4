"""The README's library example runs as printed and its gradient claim holds."""

import re
from pathlib import Path

import torch

README = Path(__file__).resolve().parents[2] / "README.md"


def test_readme_example_runs_and_gradients_reach_the_encoder():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    assert blocks, "README has no python example"
    namespace: dict = {}
    exec(compile(blocks[0], str(README), "exec"), namespace)
    head = namespace["model"][1]
    assert head.weight.grad is not None and bool(torch.isfinite(head.weight.grad).all())
    assert float(head.weight.grad.abs().sum()) > 0
    eta = namespace["eta"]
    assert eta.shape == (32,) and bool(torch.isfinite(eta).all())
    # the slowest feature of a Pong video is much slower than the fastest
    assert float(eta.min()) < 0.5 * float(eta.max())


def _run_example(marker: str) -> dict:
    """Run the README's first python block (its imports), then the block holding marker."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    namespace: dict = {}
    exec(compile(blocks[0], str(README), "exec"), namespace)
    example = next(b for b in blocks if marker in b)
    exec(compile(example, str(README), "exec"), namespace)
    return namespace


def test_readme_hierarchical_example_runs():
    namespace = _run_example("hsfa_stack")
    assert namespace["slow"].shape == (4, 300, 32)
    assert bool(torch.isfinite(namespace["slow"]).all())


def test_readme_online_example_runs():
    namespace = _run_example("online_sfa_stack")
    layers = namespace["online_layers"](namespace["stack"])
    assert [m.solves for m in layers] == [2, 1, 1, 1, 1]  # the sweep refitted layer 1

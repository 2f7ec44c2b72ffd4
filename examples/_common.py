"""Shared by the tutorial scripts: the figure directory and a matplotlib that may be absent."""

from __future__ import annotations

import importlib.util
from pathlib import Path

FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures"


def pyplot():
    """matplotlib.pyplot with the file-only Agg backend, or None without matplotlib (the
    `plots` extra); the scripts then skip their figure and say so."""
    if importlib.util.find_spec("matplotlib") is None:
        print("matplotlib not installed (pip install -e '.[plots]'): no figure")
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt

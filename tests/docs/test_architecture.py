"""docs/architecture.md stays true: every file its tables name exists, and every module of
the package is in a table."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = (ROOT / "docs" / "architecture.md").read_text()


def _table_paths() -> set[Path]:
    """Paths in the first column of the tables, relative to their package."""
    paths = set()
    for line in DOC.splitlines():
        m = re.match(r"\| `([^`]+)`(?:, `([^`]+)`)? \|", line)
        if not m or m.group(1) == "path":
            continue
        for name in filter(None, m.groups()):
            base = ROOT / "torch_sfa" / "experiment" if "/" not in name else ROOT / "torch_sfa"
            paths.add(base / name if (base / name).exists() else ROOT / "torch_sfa" / name)
    return paths


def test_every_named_file_exists():
    missing = [str(p.relative_to(ROOT)) for p in _table_paths() if not p.exists()]
    assert not missing, missing


def test_every_module_is_described():
    named = {p.resolve() for p in _table_paths()}
    modules = {p.resolve() for p in (ROOT / "torch_sfa").rglob("*.py") if p.name != "__init__.py"}
    undocumented = sorted(str(p.relative_to(ROOT)) for p in modules - named)
    assert not undocumented, undocumented

"""The house's imports run one way (issue 18): plant, belief, mpc and navigation sit below
systems, systems below diagrams, diagrams below bench and the command line."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ubot"
#: layer -> the packages it must never import
FORBIDDEN = {
    "plant": {"systems", "diagrams", "bench", "cli", "demo", "perception", "sweep"},
    "belief": {"systems", "diagrams", "bench", "cli", "demo", "perception", "sweep"},
    "mpc": {"systems", "diagrams", "bench", "cli", "demo", "perception", "sweep"},
    "navigation": {"systems", "diagrams", "bench", "cli", "demo", "perception", "sweep"},
    "systems": {"diagrams", "bench", "cli", "demo", "sweep"},
    "diagrams": {"bench", "cli", "demo", "sweep"},
    "sweep": {"bench", "cli", "demo"},
}


def _imported_packages(path: Path, package: Path = PACKAGE) -> set[str]:
    """Top-level ``ubot`` subpackages imported anywhere in ``path`` (lazy imports included)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    depth = len(path.relative_to(package).parts) - 1  # 1 for ubot/belief/x.py
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0 and node.module and node.module.startswith("ubot."):
                out.add(node.module.split(".")[1])
            elif node.level > depth and node.level - depth == 1:
                if node.module:
                    out.add(node.module.split(".")[0])
                else:
                    out.update(a.name for a in node.names)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("ubot."):
                    out.add(a.name.split(".")[1])
    return out


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_no_upward_imports(layer):
    offenders = {}
    for path in sorted((PACKAGE / layer).rglob("*.py")):
        bad = _imported_packages(path) & FORBIDDEN[layer]
        if bad:
            offenders[str(path.relative_to(PACKAGE))] = sorted(bad)
    assert not offenders, f"upward imports from ubot/{layer}: {offenders}"


def test_the_checker_sees_a_lazy_upward_import(tmp_path):
    """The grep must catch what it is for: a relative import inside a function.  The probe lives
    in a copy of the package layout under ``tmp_path``, never in ``ubot/`` itself: a sweep test
    on another xdist worker hashing the sources would see it come and go."""
    fake = tmp_path / "ubot" / "belief" / "_layering_probe.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("def f():\n    from ..diagrams.visualize import start_meshcat\n")
    assert "diagrams" in _imported_packages(fake, tmp_path / "ubot")

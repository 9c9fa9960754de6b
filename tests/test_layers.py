"""Layers import downwards only: autolabel <- service <- worker <- console (the console script)."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ["autolabel", "service", "worker", "console"]
"""Bottom to top: each package may import only the ones before it."""


def imported_packages(package: str) -> dict[str, set[str]]:
    """Top-level packages each module of `package` imports, at module level or in functions."""
    found = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
        found[str(path.relative_to(ROOT))] = names
    return found


def test_no_layer_imports_a_layer_above_it():
    upward = {}
    for i, package in enumerate(LAYERS):
        above = set(LAYERS[i + 1:])
        for module, names in imported_packages(package).items():
            if names & above:
                upward[module] = sorted(names & above)
    assert upward == {}
    assert "worker" in set().union(*imported_packages("console").values())

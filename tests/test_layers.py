"""The layering of docs/architecture.md holds: each layer of the library imports only the
layers before it (and the package's private helpers and errors), never the command line.

Every ``import`` and ``from ... import`` in each layer's files is read from its syntax tree,
function-level imports included (a lazy import is still a dependency).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "robustmbs"
#: The layers in order, as docs/architecture.md lists them.
LAYERS = ("multibody", "models", "comfort", "solvers", "stochastic", "design", "study")
#: Top-level modules above every layer (only the command line uses them).
ABOVE = ("cli", "_warmup", "__main__")


def _imported(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, robustmbs submodule) of every import of robustmbs in ``tree``."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "robustmbs":  # from robustmbs import design as rd
                out += [(node.lineno, f"robustmbs.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, node.module))
    return [(line, m.split(".")[1]) for line, m in out if m.startswith("robustmbs.")]


@pytest.mark.parametrize("layer", LAYERS)
def test_each_layer_imports_only_the_layers_before_it(layer):
    allowed = set(LAYERS[: LAYERS.index(layer) + 1])
    later = set(LAYERS) - allowed
    bad = []
    paths = sorted((SRC / layer).rglob("*.py"))
    assert len(paths) >= 2, f"no sources found for the layer {layer!r} under {SRC}"
    for path in paths:
        for line, sub in _imported(ast.parse(path.read_text("utf-8"))):
            if sub in later or sub in ABOVE:
                bad.append(f"{path.relative_to(SRC)}:{line} imports robustmbs.{sub}")
    assert not bad, bad


def test_the_layers_are_the_packages_and_the_architecture_lists_them_in_order():
    packages = {p.name for p in SRC.iterdir() if (p / "__init__.py").is_file()}
    assert packages == set(LAYERS)
    text = (SRC.parents[1] / "docs" / "architecture.md").read_text("utf-8")
    where = [text.index(f"robustmbs.{name} ") for name in LAYERS]
    assert where == sorted(where)


def test_the_checker_sees_every_form_of_import():
    tree = ast.parse("import robustmbs.study\nfrom robustmbs import design as rd\n"
                     "def f():\n    from robustmbs.cli import app\nfrom . import x\n")
    assert _imported(tree) == [(1, "study"), (2, "design"), (4, "cli")]

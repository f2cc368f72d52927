"""The package's three layers import only the ones below them."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "sb3_ct"
LIBRARY = ("common", "ctddpg", "dau", "ctspg", "qlearning", "envs")
CONCRETE_ALGORITHMS = ("sb3_ct.ctddpg", "sb3_ct.dau", "sb3_ct.ctspg", "sb3_ct.qlearning")


def imported_modules(path: Path) -> set[str]:
    modules = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            modules |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            modules.add(node.module)
    return modules


@pytest.mark.parametrize(
    "layer,forbidden",
    [
        *[(folder, ("sb3_ct.zoo", "sb3_ct.experiments", "rl_zoo3")) for folder in LIBRARY],
        ("zoo", ("sb3_ct.experiments",)),
        ("common", CONCRETE_ALGORITHMS),
    ],
)
def test_layers_import_only_the_ones_below(layer, forbidden):
    for path in sorted((PACKAGE / layer).glob("*.py")):
        bad = sorted(m for m in imported_modules(path) if m.startswith(forbidden))
        assert not bad, f"{path.relative_to(PACKAGE.parent)} imports {bad}"

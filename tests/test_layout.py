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


ROOT = PACKAGE.parent
README = ROOT / "README.md"


def heading_anchors(text: str) -> set[str]:
    """The anchors GitHub gives a page's headings, and its explicit ``<a id="...">`` anchors."""
    import re

    anchors, fence = set(), False
    for line in text.splitlines():
        if line.startswith("```"):
            fence = not fence
        match = re.match(r"#+ (.*)", line)
        if match and not fence:
            anchors.add(re.sub(r"[^\w\- ]", "", match.group(1).strip().lower()).replace(" ", "-"))
    return anchors | set(re.findall(r'<a id="([^"]+)"', text))


def test_zoo_modules_import_one_way():
    # registration is the lower module: the experiment manager (which holds register()) imports it, not back
    imported = imported_modules(PACKAGE / "zoo" / "registration.py")
    assert not any(module.startswith("sb3_ct.zoo.experiment_manager") for module in imported)


@pytest.mark.parametrize("page", [README, *sorted((ROOT / "docs").glob("*.md"))], ids=lambda path: path.name)
def test_links_point_to_files_and_anchors_that_exist(page):
    import re

    text = page.read_text()
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        assert resolved.exists(), f"{page.name} links to {target}, which does not exist"
        if anchor and resolved.suffix == ".md":
            assert anchor in heading_anchors(resolved.read_text()), f"{page.name} links to {target}: no such anchor"


def test_readme_leads_with_the_answer_and_names_every_part():
    text = README.read_text()
    assert len(text) < 10_500, f"README.md has {len(text)} characters: keep it to about 10k, move details to docs/"
    assert "| claim (paper Section 5) | verdict |" in text  # the claims table
    assert "![" in text.split("## The two commands")[0]  # a figure before the commands
    for sweep in sorted((ROOT / "sweeps").glob("*.yml")):
        assert f"sweeps/{sweep.name}" in text, f"README's 'Reproducing the paper' does not name sweeps/{sweep.name}"
    layout = text.split("## Development")[1]
    for folder in sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists() or p.name == "zoo_configs"):
        assert f"sb3_ct/{folder}/" in layout, f"README's layout does not list sb3_ct/{folder}/"


def test_the_commands_in_the_readme_name_what_exists():
    import re
    import subprocess
    import sys

    import yaml

    from sb3_ct.experiments.sweep import SweepSpec

    text = README.read_text()
    commands = re.findall(r"^((?:sb3-ct-\w+|python|make) [^\n`|]+)", text, flags=re.M)
    commands += re.findall(r"`((?:sb3-ct-\w+|python) [^`]+)`", text)
    scripts = {}
    for command in commands:
        words = command.split()
        if words[0] == "sb3-ct-sweep":
            SweepSpec.from_file(ROOT / words[1])  # parses, and every cell's keys are known to its algorithm
        elif words[0] == "python":
            assert (ROOT / words[1]).is_file(), command
            scripts.setdefault(words[1], set()).update(w.split("=")[0] for w in words[2:] if w.startswith("--"))
        elif words[0] in ("sb3-ct-train", "sb3-ct-enjoy"):
            algo, env = words[words.index("--algo") + 1], words[words.index("--env") + 1]
            entries = yaml.safe_load((PACKAGE / "zoo_configs" / f"{algo}.yml").read_text())
            assert env in entries, f"{command}: zoo_configs/{algo}.yml has no entry for {env}"
        elif words[0] == "make":
            assert f"\n{words[1]}:" in (ROOT / "Makefile").read_text(), command
    for script, flags in scripts.items():  # the flags a command uses are the script's
        shown = subprocess.run([sys.executable, str(ROOT / script), "--help"], capture_output=True, text=True, timeout=120)
        assert shown.returncode == 0, shown.stderr[-2000:]
        assert all(flag in shown.stdout for flag in flags), (script, flags)


CORE = ("common", "ctddpg", "dau", "ctspg", "qlearning", "envs", "zoo")


@pytest.mark.parametrize("layer", CORE)
def test_the_core_neither_imports_nor_mentions_the_experimental_options(layer):
    # sb3_ct.experimental builds on the core through its public classes and the one extension point
    # (CTDDPG._critic_losses); the core keeps no argument, hook or network that only it uses
    for path in sorted((PACKAGE / layer).glob("*.py")):
        assert not any(m.startswith("sb3_ct.experimental") for m in imported_modules(path)), path.name
        assert "sb3_ct.experimental" not in path.read_text(), f"{path.relative_to(PACKAGE.parent)} mentions it"


def test_modules_are_short_enough_to_read_in_one_sitting():
    sizes = {path.relative_to(PACKAGE).as_posix(): len(path.read_text().splitlines()) for path in PACKAGE.rglob("*.py")}
    assert sizes["common/off_policy.py"] < 400, sizes["common/off_policy.py"]
    long = {name: lines for name, lines in sizes.items() if lines > 500}
    assert not long, f"split these modules: {long}"

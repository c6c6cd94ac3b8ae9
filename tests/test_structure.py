"""The package's structure holds: no import cycles, configs that document themselves, modules that
name their chapter, and a README package table that matches the tree."""

import ast
import dataclasses
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "ffksm_lite"
MODULES = sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def _name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Package modules ``path`` imports, at module level or inside functions."""
    me = _name(path)
    base = me.split(".") if path.name == "__init__.py" else me.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            target = base[: len(base) - (node.level - 1)] + ([node.module] if node.module else [])
            names = [".".join(target)] if node.module else [".".join(target + [a.name]) for a in node.names]
            out.update(names)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("ffksm_lite"):
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("ffksm_lite"))
    return out - {me}


def test_no_module_imports_one_that_imports_it_back():
    graph = {_name(p): _imports(p) for p in MODULES}
    graph = {m: {d for d in deps if d in graph} for m, deps in graph.items()}

    def reaches(start: str, goal: str) -> bool:
        seen, stack = set(), [start]
        while stack:
            m = stack.pop()
            if m == goal:
                return True
            if m not in seen:
                seen.add(m)
                stack.extend(graph[m])
        return False

    cycles = sorted({tuple(sorted((m, d))) for m, deps in graph.items() for d in deps if reaches(d, m)})
    assert not cycles, f"import cycles: {cycles}"
    assert graph["ffksm_lite.robot.urdf"] and "ffksm_lite.robot.body" not in graph["ffksm_lite.robot.urdf"]  # the old cycle


def _configs():
    for path in MODULES:
        if path.name == "__main__.py":
            continue
        mod = importlib.import_module(_name(path))
        for name, obj in vars(mod).items():
            if (
                isinstance(obj, type)
                and dataclasses.is_dataclass(obj)
                and name.endswith("Config")
                and obj.__module__ == mod.__name__
            ):
                yield obj


@pytest.mark.parametrize("cls", list(_configs()), ids=lambda c: c.__name__)
def test_every_config_documents_itself(cls):
    assert cls.__doc__ and not cls.__doc__.startswith(cls.__name__ + "("), f"{cls.__name__} has no docstring"
    undocumented = [f.name for f in dataclasses.fields(cls) if not f.metadata.get("help")]
    assert not undocumented, f"{cls.__name__} fields without help: {undocumented}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_every_module_names_the_chapter_that_explains_it(path):
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    assert re.search(r"[Cc]hapters? \d|Infrastructure of the book|names the chapter", doc), f"{path.name}: which chapter?"


def test_the_readme_package_table_matches_the_tree():
    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("## What is in the package") : readme.index("## Decisions")]
    rows = [line for line in table.splitlines() if line.startswith("| `")]
    listed = set()
    for row in rows:
        first, idea = row.split(" | ", 1)
        if first.startswith("| `rig/`"):
            listed.update(f"rig.{m}" for m in re.findall(r"`([a-z_]+)`(?= \(| and `)", idea))
        else:
            listed.update(re.findall(r"`([a-z_]+)`", first))
    tree = {_name(p).removeprefix("ffksm_lite.") for p in MODULES} - {"ffksm_lite", "__main__", "rig"}
    assert listed == tree, (
        f"in the tree, not the README: {sorted(tree - listed)}; in the README, not the tree: {sorted(listed - tree)}"
    )


def test_the_command_line_is_made_from_the_configs():
    from ffksm_lite.cli import build_parser
    from ffksm_lite.config import help_of
    from ffksm_lite.selfmodel.train import TrainConfig

    train = next(a for a in build_parser()._actions if a.dest == "verb").choices["train"]
    options = {a.dest: a for a in train._actions}
    for f in dataclasses.fields(TrainConfig):
        assert f.name in options, f"train has no option for TrainConfig.{f.name}"
        assert options[f.name].default == f.default and help_of(TrainConfig, f.name) in options[f.name].help

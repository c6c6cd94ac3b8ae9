"""The package's structure holds: layers as folders that import only downwards, no import cycles,
small modules and functions, configs that document themselves, modules and folders that name
their chapter, and chapters that import only the layers they build on."""

import ast
import dataclasses
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "ffksm_lite"
MODULES = sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)

#: the layers, lowest first: a module imports only from its own layer or a lower one
RANK = {"base": 0, "robot": 1, "collection": 2, "selfmodel": 3, "tasks": 4, "rig": 4, "viz": 5, "book": 6, "cli": 7}
FOLDERS = [layer for layer in RANK if layer != "base"]

#: the highest layer each chapter explains (it may import that layer and those below it, and the
#: book's machinery and pictures every chapter uses)
CHAPTER_LAYER = {
    "01_data_collection": "collection",
    "02_segmentation": "collection",
    "03_self_model": "selfmodel",
    "04_rendering_comparison": "selfmodel",
    "05_morphology_and_evaluation": "selfmodel",
    "06_ik_spiral": "tasks",
    "07_rrt_planning": "tasks",
    "08_damage_recovery": "tasks",
    "09_real_robot": "rig",
    "10_your_own_arm": "tasks",
}
EVERY_CHAPTER_MAY = {"base", "viz", "book"}

MAX_MODULE_LINES, MAX_FUNCTION_LINES = 500, 100


def _name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _layer(dotted: str) -> str:
    parts = dotted.split(".")
    if dotted == "ffksm_lite.__main__":
        return "cli"  # ``python -m ffksm_lite`` is the command line
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] in RANK) else "base"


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
            out.update(f"{node.module}.{a.name}" for a in node.names)  # `from ffksm_lite.x import module`
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("ffksm_lite"))
    known = {_name(p) for p in MODULES}
    return {m for m in out if m in known} - {me}


GRAPH = {_name(p): _imports(p) for p in MODULES}


def test_no_module_imports_one_that_imports_it_back():
    def reaches(start: str, goal: str) -> bool:
        seen, stack = set(), [start]
        while stack:
            m = stack.pop()
            if m == goal:
                return True
            if m not in seen:
                seen.add(m)
                stack.extend(GRAPH[m])
        return False

    cycles = sorted({tuple(sorted((m, d))) for m, deps in GRAPH.items() for d in deps if reaches(d, m)})
    assert not cycles, f"import cycles: {cycles}"


def test_no_module_imports_a_layer_above_its_own_nor_a_sibling_layer():
    wrong = []
    for m, deps in GRAPH.items():
        mine = _layer(m)
        for d in sorted(deps):
            theirs = _layer(d)
            if d != "ffksm_lite" and theirs != mine and RANK[theirs] >= RANK[mine]:
                wrong.append(f"{m} ({mine}) imports {d} ({theirs})")
    assert not wrong, "imports against the layers:\n" + "\n".join(wrong)


def test_every_layer_is_a_folder_that_says_what_it_holds_and_which_chapters_explain_it():
    for layer in FOLDERS:
        init = PKG / layer / "__init__.py"
        assert init.exists(), f"ffksm_lite/{layer}/ has no __init__.py"
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        assert len(doc.split()) >= 30, f"ffksm_lite/{layer}/__init__.py: say what the layer holds"
        assert re.search(r"[Cc]hapters? \d|[Nn]o chapter explains it|every chapter", doc), f"{layer}: which chapters?"
        assert not [s for s in ast.parse(init.read_text()).body if not isinstance(s, ast.Expr)], (
            f"ffksm_lite/{layer}/__init__.py runs code; a layer's __init__ only documents it"
        )


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_every_module_names_the_chapter_that_explains_it(path):
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    assert re.search(r"[Cc]hapters? \d|[Nn]o chapter explains it", doc), f"{path.name}: which chapter?"


def test_no_module_over_500_lines_and_no_function_over_100():
    long_modules, long_functions = [], []
    for p in MODULES:
        text = p.read_text()
        n = len(text.splitlines())
        if n > MAX_MODULE_LINES:
            long_modules.append(f"{p.relative_to(ROOT)}: {n} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long_functions.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name}: {length} lines")
    assert not long_modules and not long_functions, (
        f"over {MAX_MODULE_LINES} lines: {long_modules}; functions over {MAX_FUNCTION_LINES} lines: {long_functions}"
    )


def _chapter_imports(nb: Path) -> dict[str, list[str]]:
    """The package modules a chapter's code imports, by layer."""
    from ffksm_lite.book.fingerprint import code_cells

    names = set()
    for cell in code_cells(nb):
        code = "\n".join("" if ln.lstrip().startswith(("%", "!")) else ln for ln in cell.splitlines())
        for node in ast.walk(ast.parse(code)):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("ffksm_lite"):
                names.add(node.module)
            elif isinstance(node, ast.Import):
                names.update(a.name for a in node.names if a.name.startswith("ffksm_lite"))
    by_layer: dict[str, list[str]] = {}
    for n in sorted(names):
        by_layer.setdefault(_layer(n), []).append(n)
    return by_layer


@pytest.mark.parametrize("chapter", sorted(CHAPTER_LAYER))
def test_a_chapter_imports_only_the_layers_it_builds_on(chapter):
    by_layer = _chapter_imports(ROOT / "notebooks" / f"{chapter}.py")
    top = RANK[CHAPTER_LAYER[chapter]]
    above = {
        layer: mods
        for layer, mods in by_layer.items()
        if layer not in EVERY_CHAPTER_MAY and (RANK[layer] > top or (RANK[layer] == top and layer != CHAPTER_LAYER[chapter]))
    }
    listing = "; ".join(f"{layer}: {', '.join(m)}" for layer, m in sorted(by_layer.items()))
    assert not above, f"{chapter} explains {CHAPTER_LAYER[chapter]} but imports {above} (all its imports: {listing})"
    assert CHAPTER_LAYER[chapter] in by_layer, f"{chapter} explains {CHAPTER_LAYER[chapter]} but imports none of it ({listing})"


def test_every_chapter_is_placed_in_a_layer():
    assert sorted(CHAPTER_LAYER) == sorted(p.stem for p in (ROOT / "notebooks").glob("[0-9][0-9]_*.py"))


def _configs():
    for path in MODULES:
        if path.name == "__main__.py":
            continue
        mod = importlib.import_module(_name(path))
        for name, obj in vars(mod).items():
            if (
                isinstance(obj, type)
                and dataclasses.is_dataclass(obj)
                and name.endswith(("Config", "Scale"))
                and obj.__module__ == mod.__name__
            ):
                yield obj


@pytest.mark.parametrize("cls", list(_configs()), ids=lambda c: c.__name__)
def test_every_config_documents_itself(cls):
    assert cls.__doc__ and not cls.__doc__.startswith(cls.__name__ + "("), f"{cls.__name__} has no docstring"
    undocumented = [f.name for f in dataclasses.fields(cls) if not f.metadata.get("help")]
    assert not undocumented, f"{cls.__name__} fields without help: {undocumented}"


def test_the_readme_layout_names_every_layer():
    readme = (ROOT / "README.md").read_text()
    layout = readme[readme.index("## Layout") :]
    missing = [f"ffksm_lite/{layer}/" for layer in FOLDERS if f"ffksm_lite/{layer}/" not in layout]
    assert not missing, f"README.md's layout leaves out {missing}"


def test_the_command_line_is_made_from_the_configs():
    from ffksm_lite.cli.main import build_parser
    from ffksm_lite.config import help_of
    from ffksm_lite.selfmodel.train_config import TrainConfig

    train = next(a for a in build_parser()._actions if a.dest == "verb").choices["train"]
    options = {a.dest: a for a in train._actions}
    for f in dataclasses.fields(TrainConfig):
        assert f.name in options, f"train has no option for TrainConfig.{f.name}"
        assert options[f.name].default == f.default and help_of(TrainConfig, f.name) in options[f.name].help

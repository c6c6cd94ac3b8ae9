"""What a chapter's results depend on, as one content hash: re-run a chapter only when it changed.

A chapter's figures are a function of its code cells, the profile, the package modules it imports
(directly or through other modules, found by reading their ``import`` statements, those inside
functions included), the pinned environment, the shipped data (``data/``), and the chapters whose
outputs it reads (``reads`` in ``book/toc.yml``). :func:`chapter_key` hashes exactly that. Not in
it, on purpose:

* the chapter's Markdown cells: prose does not change a figure, so editing an explanation or an
  equation re-runs nothing (``reproduce`` copies the new prose into the executed notebook);
* package modules the chapter never imports: a change to the HTML builder, the CLI or the rig's
  drivers re-runs no simulated chapter;
* the other profiles: of ``ffksm_lite/book/profiles.py`` a chapter's key holds the values of the profile
  it runs at and the module's code (:func:`profile_sha256`), so making the ci profile smaller
  re-runs no book chapter. Its metrics record the same (``ffksm_lite/book/profiles.py#profile=book``),
  so its figures stay current. The modules the profiles module imports for its configs' classes
  (the experiments') are not followed from it: the values stand for what the chapter reads of
  them, and a chapter that runs an experiment imports its module itself.

:func:`code_sha256` is also what a chapter's metrics record as its own code, so a prose edit does
not mark its figures stale either.

No chapter explains it; the book's pages on decisions and measurements describe it.
"""

from __future__ import annotations

import ast
import hashlib
import sys
import types
from pathlib import Path

from ffksm_lite.files import sha256_file
from ffksm_lite.paths import repository_root

__all__ = [
    "PACKAGE",
    "PROFILES_MODULE",
    "PROFILE_TAG",
    "code_cells",
    "code_sha256",
    "imported_modules",
    "inputs_sha256",
    "profile_sha256",
    "chapter_key",
    "CODE_CELLS",
    "tag_profile",
    "modules_changed",
]

PACKAGE = "ffksm_lite"
PROFILES_MODULE = "ffksm_lite/book/profiles.py"
PROFILE_TAG = "#profile="  # a recorded "ffksm_lite/book/profiles.py#profile=NAME" is the values of profile NAME


def code_cells(source: str | Path) -> list[str]:
    """The sources of a py:percent notebook's code cells, in order (jupytext's reading)."""
    import jupytext

    nb = jupytext.read(Path(source))
    return [c.source for c in nb.cells if c.cell_type == "code"]


def code_sha256(source: str | Path, cells: list[str] | None = None) -> str:
    """SHA-256 of a notebook's code cells (its Markdown cells left out); ``cells``: already read."""
    h = hashlib.sha256()
    for cell in code_cells(source) if cells is None else cells:
        h.update(cell.encode() + b"\0")
    return h.hexdigest()


def _module_path(root: Path, dotted: str) -> Path | None:
    base = root.joinpath(*dotted.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def _imports(code: str, package: str | None, where: str) -> set[str]:
    """Dotted names of the package modules a piece of code imports (``package``: the dotted package
    the code lives in, for relative imports; None for a notebook)."""
    try:
        tree = ast.parse(code)
    except SyntaxError as exc:
        raise ValueError(f"{where}: cannot read its imports ({exc})") from None
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if package is None:
                    continue
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            names.add(mod)
            names |= {f"{mod}.{a.name}" for a in node.names}  # `from pkg import module`
    return {n for n in names if n == PACKAGE or n.startswith(PACKAGE + ".")}


def imported_modules(source: str | Path, root: Path, cells: list[str] | None = None) -> list[str]:
    """The package modules (paths relative to ``root``) a notebook imports, transitively, with the
    ``__init__`` of every package on the way (importing ``a.b`` runs ``a/__init__.py``); ``cells``:
    its code cells, already read."""
    code = "\n".join(_strip_magics(c) for c in (code_cells(source) if cells is None else cells))
    todo = sorted(_imports(code, None, str(source)))
    seen: dict[str, Path] = {}
    while todo:
        name = todo.pop()
        parts = name.split(".")
        for k in range(1, len(parts) + 1):  # the parents' __init__ run first
            dotted = ".".join(parts[:k])
            if dotted in seen:
                continue
            path = _module_path(root, dotted)
            if path is None:  # `from pkg import name` where name is not a module
                continue
            seen[dotted] = path
            if str(path.relative_to(root)) == PROFILES_MODULE:
                continue  # what a chapter reads of it is its profile's values (profile_sha256), not the code it imports
            package = dotted if path.name == "__init__.py" else ".".join(parts[: k - 1])
            todo += sorted(_imports(path.read_text(encoding="utf-8"), package, str(path)) - seen.keys())
    return sorted(str(p.relative_to(root)) for p in seen.values())


def _strip_magics(cell: str) -> str:
    """IPython's ``%magic`` and ``!shell`` lines are not Python; they import nothing of the package."""
    return "\n".join("" if ln.lstrip().startswith(("%", "!")) else ln for ln in cell.splitlines())


def inputs_sha256(root: Path) -> str:
    """SHA-256 of what every chapter may read besides its code: the pinned environment and the
    shipped data (all of ``data/``). The same for every chapter of a run: compute it once."""
    files = [root / "environment.txt"]
    if (root / "data").is_dir():
        files += sorted(p for p in (root / "data").rglob("*") if p.is_file())
    h = hashlib.sha256()
    for f in files:
        if f.exists():
            h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def profile_sha256(root: Path, name: str) -> str:
    """What a chapter run at profile ``name`` depends on of ``root``'s ``ffksm_lite/book/profiles.py``,
    as the file is now: that profile's values
    (:meth:`~ffksm_lite.book.profiles.Profile.values_sha256`) and the module's source outside the
    ``PROFILES`` table (the dataclass, ``get_profile``), so an edit of another profile's values
    changes nothing and any other edit changes every profile's hash. ``name`` empty: a measurement
    that reads no profile (the shipped models' training and scoring), which depends on the source
    outside the table only, so no edit of the table's values makes it stale. Read from the file's
    text, not from a cached import or its bytecode. Raises ValueError for a profile the file lacks."""
    path = Path(root) / PROFILES_MODULE
    source = path.read_text(encoding="utf-8")
    if not name:
        return hashlib.sha256(b"no profile\0" + _outside_table(source, path).encode()).hexdigest()
    module_name = "_ffksm_profiles_snapshot"
    module = types.ModuleType(module_name)
    sys.modules[module_name] = module  # dataclasses looks a class's module up while it is made
    try:
        exec(compile(source, str(path), "exec"), module.__dict__)
    finally:
        del sys.modules[module_name]
    if name not in module.PROFILES:
        raise ValueError(f"{path}: no profile {name!r} (it has {', '.join(module.PROFILES)})")
    rest = _outside_table(source, path)
    return hashlib.sha256(module.PROFILES[name].values_sha256().encode() + b"\0" + rest.encode()).hexdigest()


def _outside_table(source: str, path: Path) -> str:
    """The profiles module's source less its ``PROFILES = {...}`` statement."""
    table = _assignment_of(ast.parse(source), "PROFILES", path)
    lines = source.splitlines(keepends=True)
    return "".join(lines[: table.lineno - 1] + lines[table.end_lineno :])


def _assignment_of(tree: ast.Module, name: str, where: Path) -> ast.stmt:
    """The module-level statement that assigns ``name``."""
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            return node
    raise ValueError(f"{where}: no module-level {name} = ...")


def chapter_key(source: str | Path, profile: str, root: Path, read_keys: list[str] = (), inputs_sha: str | None = None) -> str:
    """A chapter's content hash (see the module's docstring for what it covers and what not);
    ``inputs_sha``: :func:`inputs_sha256` of ``root``, when the caller has it already."""
    cells = code_cells(source)
    h = hashlib.sha256()
    h.update(b"code\0" + code_sha256(source, cells).encode() + b"\0profile\0" + profile.encode() + b"\0")
    for rel in imported_modules(source, root, cells):
        content = profile_sha256(root, profile).encode() if rel == PROFILES_MODULE else (root / rel).read_bytes()
        h.update(rel.encode() + b"\0" + content + b"\0")
    h.update(b"inputs\0" + (inputs_sha or inputs_sha256(root)).encode() + b"\0")
    for k in read_keys:
        h.update(b"reads\0" + k.encode() + b"\0")
    return h.hexdigest()


# --- what a recorded hash means now ------------------------------------------------------------
CODE_CELLS = "#code"  # a recorded path ending so is a notebook's code cells (its prose left out)


def tag_profile(modules: dict[str, str], profile: str, root: Path) -> dict[str, str]:
    """``modules`` (a measurement's :func:`~ffksm_lite.provenance.code_version` record) with the
    profiles module's file hash replaced by what a measurement at ``profile`` depends on of it
    (:func:`profile_sha256`, recorded as ``ffksm_lite/book/profiles.py#profile=NAME``): editing
    another profile's values leaves the figure current. A profile the file lacks keeps the whole file."""
    if PROFILES_MODULE not in modules:
        return modules
    try:
        sha = profile_sha256(root, profile)
    except ValueError:
        return modules
    out = {k: v for k, v in modules.items() if k != PROFILES_MODULE}
    out[f"{PROFILES_MODULE}{PROFILE_TAG}{profile}"] = sha
    return out


def modules_changed(modules: dict[str, str] | None, root: Path | None = None) -> list[str]:
    """Which of the recorded ``modules`` (path -> sha256) differ from ``root``'s files now;
    every one of them when nothing was recorded (a figure of unknown code). A path ending in
    :data:`CODE_CELLS` is a notebook whose code cells were recorded (:func:`code_sha256`): editing
    its prose leaves its figures current; ``ffksm_lite/book/profiles.py#profile=NAME`` is the values
    of the profile the figure was measured at: editing another profile leaves it current."""
    if not modules:
        return ["(no code recorded)"]
    root = root or repository_root()
    return [p for p, sha in modules.items() if _recorded_sha(root, p) != sha]


def _recorded_sha(root: Path, recorded: str) -> str | None:
    rel, tag, profile = recorded.partition(PROFILE_TAG)
    path = root / rel.removesuffix(CODE_CELLS)
    if not path.exists():
        return None
    if tag:
        if rel != PROFILES_MODULE:
            return None  # not a key this book writes: of unknown code
        try:
            return profile_sha256(root, profile)
        except Exception:  # the profile is gone, or the file does not run now: of other code
            return None
    if recorded.endswith(CODE_CELLS):
        return code_sha256(path)
    return sha256_file(path)

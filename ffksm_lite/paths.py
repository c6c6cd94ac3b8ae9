"""The repository's folders, named once: where the package, the chapters, the shipped data and the
measurements live. Every layer that needs a path of the repository asks here, so that nothing low
depends on the book's machinery.

Used by every chapter (the shipped data, the scenes); no chapter explains it.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["repository_root", "data_dir", "shipped_dir", "scenes_dir", "notebooks_dir", "book_dir", "measurements_dir"]


def repository_root() -> Path:
    """The folder that holds the ``ffksm_lite`` package (the repository, for a checkout)."""
    return Path(__file__).resolve().parents[1]


def data_dir(root: Path | None = None) -> Path:
    """``data/``: what the book ships (trained checkpoints, scenes, the spiral)."""
    return (root or repository_root()) / "data"


def shipped_dir(root: Path | None = None) -> Path:
    """``data/checkpoints``: the shipped self-models."""
    return data_dir(root) / "checkpoints"


def scenes_dir(root: Path | None = None) -> Path:
    """``data/scenes``: the planning scene and the paper's spiral."""
    return data_dir(root) / "scenes"


def notebooks_dir(root: Path | None = None) -> Path:
    """``notebooks/``: the chapters (py:percent sources and their paired .ipynb)."""
    d = (root or repository_root()) / "notebooks"
    if not d.is_dir():
        raise FileNotFoundError(f"{d}: the book's notebooks folder is missing (is ffksm_lite installed from the repository?)")
    return d


def book_dir(root: Path | None = None) -> Path:
    """``book/``: the chapter order (``toc.yml``), the book's own pages and its recorded results."""
    return (root or repository_root()) / "book"


def measurements_dir(root: Path | None = None) -> Path:
    """``benchmarks/results``: what the benchmarks measured, one JSON file each."""
    return (root or repository_root()) / "benchmarks" / "results"

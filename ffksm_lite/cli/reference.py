"""The command line's reference, generated from its parser: the ``cli`` block of the book's
command-line page (``book/cli.md``), and the full set of the book's generated blocks with it.

No chapter explains it; the book's command-line page is its output.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ffksm_lite.book.pages import BLOCKS, table_markdown

__all__ = ["reference_block", "generated_blocks"]


def reference_block(root: Path, parser: argparse.ArgumentParser) -> str:
    """Every verb of ``python -m ffksm_lite``: its help, its usage and every option with its help."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    parts = []
    for name, p in sub.choices.items():
        rows = []
        for a in p._actions:
            if isinstance(a, argparse._HelpAction):
                continue
            if isinstance(a, argparse._SubParsersAction):
                rows += [[f"`{n}`", q.description or ""] for n, q in a.choices.items()]
                continue
            flag = ", ".join(a.option_strings) or a.dest
            rows.append([f"`{flag}`", " ".join((a.help or "").replace("%%", "%").split())])
        parts.append(
            f"### `{name}`\n\n{' '.join((p.description or '').split())}\n\n{table_markdown(['option', 'what it does'], rows)}"
        )
    return "\n\n".join(parts)


def generated_blocks(parser: argparse.ArgumentParser) -> dict:
    """Every generated block's renderer: the book's (:data:`ffksm_lite.book.pages.BLOCKS`) and ``cli``,
    the reference of ``parser`` (:func:`ffksm_lite.cli.main.build_parser`'s)."""
    return {**BLOCKS, "cli": lambda root: reference_block(root, parser)}

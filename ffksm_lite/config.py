"""Dataclass configs that document themselves, and the command-line options made from them.

A config field carries its help in its metadata (:func:`option`); :func:`add_options` turns the
fields of a config class into ``--kebab-case`` options with the field's type, choices and default
(the ``--help`` text says the default), and :func:`from_options` builds the config back from the
parsed arguments. So a setting is typed, documented and defaulted once, in its config, and the
command line (:mod:`ffksm_lite.cli`) cannot drift from it.

Infrastructure of the book, not the paper: no chapter explains it; the README does.
"""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from typing import Any

__all__ = ["option", "help_of", "add_options", "from_options"]


def option(
    default: Any = dataclasses.MISSING,
    help: str = "",
    *,
    choices: tuple | None = None,
    metavar: str | None = None,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with its help text (and, for the command line, its choices)."""
    meta = {"help": help, "choices": choices, "metavar": metavar}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def help_of(cls, name: str) -> str:
    """The help text of field ``name`` of config class ``cls``."""
    return next(f for f in dataclasses.fields(cls) if f.name == name).metadata.get("help", "")


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _show(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (tuple, list)):
        return " ".join(_show(v) for v in value)
    return str(value)


def _unoptional(kind):
    """``X`` for ``X | None`` (the option then defaults to None), else ``kind``."""
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return kind


def add_options(
    parser: argparse.ArgumentParser,
    cls,
    only: tuple[str, ...] | None = None,
    skip: tuple[str, ...] = (),
    names: dict[str, str] | None = None,
    defaults: dict[str, Any] | None = None,
) -> None:
    """Add one option per field of ``cls`` (those in ``only``, less ``skip``) to ``parser``.

    ``names`` renames options (field -> option name without dashes); ``defaults`` replaces field
    defaults (a profile's scale, say). Booleans become ``--x / --no-x``; tuples take several values.
    """
    hints = typing.get_type_hints(cls)
    names, defaults = names or {}, defaults or {}
    for f in dataclasses.fields(cls):
        if (only is not None and f.name not in only) or f.name in skip:
            continue
        help_text = f.metadata.get("help")
        if not help_text:
            raise ValueError(f"{cls.__name__}.{f.name} has no help; give it one with option(..., help=...)")
        flag = "--" + names.get(f.name, f.name).replace("_", "-")
        default = defaults.get(f.name, _default(f))
        kind = _unoptional(hints[f.name])
        kw: dict[str, Any] = {"dest": f.name, "default": default, "help": f"{help_text} (default: {_show(default)})"}
        if f.metadata.get("choices"):
            kw["choices"] = f.metadata["choices"]
        if f.metadata.get("metavar"):
            kw["metavar"] = f.metadata["metavar"]
        if kind is bool:
            kw["action"] = argparse.BooleanOptionalAction
        elif typing.get_origin(kind) is tuple:
            args = typing.get_args(kind)
            kw["type"] = args[0]
            kw["nargs"] = "+" if len(args) == 2 and args[1] is Ellipsis else len(args)
        elif kind in (int, float, str):
            kw["type"] = kind
        else:
            raise TypeError(f"{cls.__name__}.{f.name}: no command-line option for type {kind}")
        parser.add_argument(flag, **kw)


def from_options(cls, args: argparse.Namespace, **overrides) -> Any:
    """An instance of ``cls`` from the parsed ``args`` (fields that are not options keep their
    defaults); the config's own checks run, so a bad value fails before any work."""
    hints = typing.get_type_hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        if hasattr(args, f.name):
            v = getattr(args, f.name)
            values[f.name] = tuple(v) if typing.get_origin(_unoptional(hints[f.name])) is tuple and v is not None else v
    return cls(**(values | overrides))

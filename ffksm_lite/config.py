"""Dataclass configs that document themselves, and the command-line options made from them.

A config field carries its help in its metadata (:func:`option`); :func:`add_options` turns the
fields of a config class into ``--kebab-case`` options with the field's type, choices and default
(the ``--help`` text says the default), and :func:`from_options` builds the config back from the
parsed arguments. So a setting is typed, documented and defaulted once, in its config, and the
command line (:mod:`ffksm_lite.cli`) cannot drift from it. A profile's configs
(:mod:`ffksm_lite.book.profiles`) give the defaults of a verb's options where the verb is sized by
``--profile``; a field that is itself a config becomes ``--field.sub`` options.

Used by every layer's configs; no chapter explains it.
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


def _flag(dest: str, names: dict[str, str]) -> str:
    """``--kebab-case`` of a field's dest; a nested field keeps its section: ``--ik.max-iterations``."""
    *head, name = dest.split(".")
    return "--" + ".".join([*head, names.get(name, name) if not head else name]).replace("_", "-")


def _profiled_help(values: dict[str, Any]) -> str:
    shown = {p: _show(v) for p, v in values.items()}
    if len(set(shown.values())) == 1:
        return f"default: the profile's, {next(iter(shown.values()))} at every profile"
    return "default: the profile's, " + ", ".join(f"{p} {v}" for p, v in shown.items())


def add_options(
    parser: argparse.ArgumentParser,
    cls,
    only: tuple[str, ...] | None = None,
    skip: tuple[str, ...] = (),
    names: dict[str, str] | None = None,
    defaults: dict[str, Any] | None = None,
    profiles: dict[str, Any] | None = None,
    also: tuple[str, dict[str, Any]] | None = None,
    prefix: str = "",
) -> None:
    """Add one option per field of ``cls`` (those in ``only``, less ``skip``) to ``parser``.

    ``names`` renames options (field -> option name without dashes); ``defaults`` replaces field
    defaults. ``profiles`` ({profile name: an instance of ``cls``}) makes the options take their
    defaults from the ``--profile`` given: each is left out of the parsed arguments unless given
    (:func:`from_options` then keeps the profile's value), and its help lists every profile's
    value; ``also`` (a label, {profile name: instance}) adds the values another section of the
    profile gives a variant of the verb (``with --checkpoint``, say). Booleans
    become ``--x / --no-x``; tuples take several values; a field that is itself a config adds its
    own fields as ``--field.sub`` options.
    """
    hints = typing.get_type_hints(cls)
    names, defaults = names or {}, defaults or {}
    for f in dataclasses.fields(cls):
        if (only is not None and f.name not in only) or f.name in skip:
            continue
        help_text = f.metadata.get("help")
        if not help_text:
            raise ValueError(f"{cls.__name__}.{f.name} has no help; give it one with option(..., help=...)")
        kind = _unoptional(hints[f.name])
        dest = prefix + f.name
        if dataclasses.is_dataclass(kind):
            inner = {p: getattr(v, f.name) for p, v in profiles.items()} if profiles else None
            inner_also = (also[0], {p: getattr(v, f.name) for p, v in also[1].items()}) if also else None
            add_options(parser, kind, profiles=inner, also=inner_also, prefix=dest + ".")
            continue
        if profiles:
            default = argparse.SUPPRESS
            shown = _profiled_help({p: getattr(v, f.name) for p, v in profiles.items()})
            other = _profiled_help({p: getattr(v, f.name) for p, v in also[1].items()}) if also else shown
            if other != shown:
                shown += f"; {also[0]}: " + other.removeprefix("default: the profile's, ")
        else:
            default = defaults.get(f.name, _default(f))
            shown = f"default: {_show(default)}"
        text = f"{help_text} ({shown})".replace("%", "%%")  # argparse formats help with %
        kw: dict[str, Any] = {"dest": dest, "default": default, "help": text}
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
        parser.add_argument(_flag(dest, names), **kw)


def from_options(cls, args: argparse.Namespace, base: Any = None, prefix: str = "", **overrides) -> Any:
    """An instance of ``cls`` from the parsed ``args``: the options given, and for the rest the
    values of ``base`` (a profile's config) or the field defaults; the config's own checks run,
    so a bad value fails before any work."""
    hints = typing.get_type_hints(cls)
    given = vars(args)
    values = {}
    for f in dataclasses.fields(cls):
        dest, kind = prefix + f.name, _unoptional(hints[f.name])
        if dataclasses.is_dataclass(kind):
            inner = getattr(base, f.name) if base is not None else None
            if any(k.startswith(dest + ".") for k in given):
                values[f.name] = from_options(kind, args, inner, dest + ".")
            elif inner is not None:
                values[f.name] = inner
        elif dest in given:
            v = given[dest]
            values[f.name] = tuple(v) if typing.get_origin(kind) is tuple and v is not None else v
        elif base is not None:
            values[f.name] = getattr(base, f.name)
    return cls(**(values | overrides))

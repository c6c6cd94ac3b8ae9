"""A command-line verb as data: its name, its help, the configs its options come from, and its handler.

A :class:`Verb` lists :class:`Section` s, each a config dataclass whose fields become options
(:func:`ffksm_lite.config.add_options`). A section with a ``profile`` takes its defaults from the
profile the verb is run at (``--profile``, one of :mod:`ffksm_lite.book.profiles`): the options
given replace single fields of that profile's config, so ``python -m ffksm_lite damage --profile
book`` runs exactly chapter 8's experiment at book scale. The handler receives the parsed
arguments and the built configs (checked before any work) and returns a result the verb prints
and, with ``--out``, writes (:func:`report`, with the machine it ran on).

No chapter explains it; the book's command-line page lists every verb and option.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ffksm_lite.config import add_options, from_options

__all__ = ["Section", "Verb", "add_verb", "configs_of", "check_out", "report", "positive_int"]


@dataclass(frozen=True)
class Section:
    """A config a verb's options come from.

    ``profile``: the field of a :class:`~ffksm_lite.book.profiles.Profile` (dotted for a nested
    one, ``own_arm.spiral``) that holds this config at each scale; None for a config that no profile
    sets (its options default to the config's own defaults). ``variant``: (another profile field,
    when it is read instead, the test on the parsed arguments), for a verb that runs two chapters'
    experiment. ``only``, ``skip``, ``names``, ``defaults`` and ``overrides`` are passed to
    :func:`~ffksm_lite.config.add_options` and :func:`~ffksm_lite.config.from_options`.
    """

    cls: type
    profile: str | None = None
    variant: tuple[str, str, Callable[[argparse.Namespace], bool]] | None = None
    only: tuple[str, ...] | None = None
    skip: tuple[str, ...] = ()
    names: dict[str, str] = field(default_factory=dict)
    defaults: dict[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return self.cls.__name__

    def profile_field(self, args: argparse.Namespace) -> str | None:
        if self.variant is not None and self.variant[2](args):
            return self.variant[0]
        return self.profile


@dataclass(frozen=True)
class Verb:
    """One verb: ``run(args, configs)`` returns the exit status; ``arguments(parser)`` adds the
    options no config holds (folders, switches). ``interrupted`` is what Ctrl-C leaves behind;
    ``out`` says what its ``--out`` names, checked writable before any work (:func:`check_out`)."""

    name: str
    help: str
    description: str
    run: Callable[[argparse.Namespace, dict[str, Any]], int]
    arguments: Callable[[argparse.ArgumentParser], None] | None = None
    sections: tuple[Section, ...] = ()
    interrupted: str = "nothing half-written is left behind"
    out: str | None = None  # what ``--out`` names: "file" (a result written after the work) or "folder"

    @property
    def profiled(self) -> bool:
        return any(s.profile for s in self.sections)


def _resolve(profile, dotted: str):
    obj = profile
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def add_verb(sub, verb: Verb) -> argparse.ArgumentParser:
    """The verb's parser: its own arguments, ``--profile`` if a section is sized by one, and every
    section's options."""
    from ffksm_lite.book.profiles import PROFILES

    p = sub.add_parser(verb.name, help=verb.help, description=verb.description)
    if verb.arguments is not None:
        verb.arguments(p)
    if verb.profiled:
        p.add_argument(
            "--profile",
            choices=tuple(PROFILES),
            default="paper",
            help="the scale (ffksm_lite.book.profiles) of every option below that says 'the profile's': the same "
            "experiment as the chapter at that profile (default: paper, the paper's sizes)",
        )
    for s in verb.sections:
        profiles = {name: _resolve(prof, s.profile) for name, prof in PROFILES.items()} if s.profile else None
        also = None
        if s.variant is not None:
            also = (s.variant[1], {name: _resolve(prof, s.variant[0]) for name, prof in PROFILES.items()})
        add_options(p, s.cls, s.only, s.skip, s.names, s.defaults, profiles, also)
    return p


def configs_of(verb: Verb, args: argparse.Namespace) -> dict[str, Any]:
    """Every section's config, built from ``args`` (and the profile's values where the section is
    sized by one); a bad value fails here, before any work."""
    from ffksm_lite.book.profiles import get_profile

    out = {}
    for s in verb.sections:
        where = s.profile_field(args)
        base = _resolve(get_profile(args.profile), where) if where else None
        out[s.key] = from_options(s.cls, args, base)
    return out


def check_out(verb: Verb, args: argparse.Namespace) -> None:
    """Refuse an ``--out`` that cannot be written before the verb does any work (a result found
    unwritable after minutes of work is lost)."""
    from ffksm_lite.files import check_writable

    out = getattr(args, "out", None)
    if verb.out is not None and out is not None:
        check_writable(out, folder=verb.out == "folder")


def report(result: dict, out: Path | None, shown: dict | None = None, indent: int | None = None) -> int:
    """Print a verb's result as JSON (``shown``: a shorter view of it) and, with ``out``, write it
    with the machine it was measured on; the verb's exit status (0)."""
    from ffksm_lite.files import atomic_write_json
    from ffksm_lite.provenance import machine_info

    if out is not None:
        atomic_write_json(out, {**result, "machine": machine_info()})
    print(json.dumps(result if shown is None else shown, indent=indent))
    return 0


def positive_int(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {n}")
    return n

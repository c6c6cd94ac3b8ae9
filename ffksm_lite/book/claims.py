"""The claims registry: every figure the book reports, with its bar, its floor and its source.

A :class:`Claim` says what is measured and how, the paper's figure and where the paper gives it
(or, for a reference figure the book did not compute, where it comes from), the **target** (the
bar of the claim: the paper's figure, an anchor the book measured, or the book's own goal, as
``target_source`` says in a reader's words) and the **floor** (what the notebook asserts at every
profile, ci included; equal to the target where the book asserts the target itself, below it where
a small ci run cannot be asked for the target, and then labelled a floor with ``floor_note``
saying why). A claim without a floor is reported, not asserted; one without a target has no bar
(a description).

Two floors, where a learned figure has them: the **floor** is the regression guard a ci run can
hold, and the **book floor** is what the chapter asserts when it runs at the book profile, near
what the book measures, ``book_floor_note`` saying how it was derived (the spread of repeated
runs, or standard errors of a fresh test set for a model whose weights are fixed). It sits within a
quarter of the figure recorded, or, for a figure that spreads more between runs (``book_spread``,
measured: the worst run over the best, less one), within that spread and a tenth more. A figure true
by construction (a capture rule, a constant, an identity) is a **check** (``kind: check``): it
guards the pipeline, is asserted the same way, and is listed apart from the claims, never counted
as a claim held.

The claims are data, one file per chapter beside this module (``claims/NN_chapter.yaml``, and
``claims/benchmarks.yaml``), each claim a mapping of :class:`Claim`'s fields, so that its target,
floor and source read at a glance; :func:`registry` reads them all once and refuses an unknown
field, a missing one or an id given twice, naming the file.

Notebooks check their figures through :class:`ClaimChecks` (the floors are asserted there and
nowhere else); the results table (:mod:`ffksm_lite.book.results`) shows, for every row, whether its
floor held and whether its target is met. An unknown claim id is an error.

No chapter explains it: every chapter checks its figures with it.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import asdict, dataclass, field
from pathlib import Path

__all__ = ["Claim", "registry", "claim", "claim_files", "Verdict", "ClaimChecks", "ClaimFloorError"]

#: the folder of the claims' data files
CLAIMS_DIR = Path(__file__).with_name("claims")
#: what a registry entry is: a claim of the book, or a check that is true by construction
KINDS = ("claim", "check")
#: the profile whose runs are held to the book floors
BOOK_PROFILE = "book"


@dataclass(frozen=True)
class Claim:
    """One measured quantity and the bars it is held to (``better``: "lower" or "higher")."""

    id: str
    text: str
    better: str
    how: str  # how the figure is computed, and where
    paper: str = "(not reported)"  # the paper's figure, as the paper gives it
    paper_source: str = ""  # where the paper (or another source) gives it
    target: float | None = None
    target_source: str = ""
    floor: float | None = None
    floor_note: str = ""  # why the floor sits where it does (required where floor != target)
    strict: bool = False  # a floor / target that must be beaten, not only reached
    book_floor: float | None = None  # asserted instead of the floor at the book profile
    book_floor_note: str = ""  # how the book floor was derived (required with it)
    book_spread: float = 0.0  # the figure's measured relative spread between book runs, where it passes a quarter
    kind: str = "claim"  # "claim", or "check": true by construction, listed apart
    bar_changed: str = ""  # a bar set or moved after its figure was known, and how (shown in its rows)

    def __post_init__(self):
        if self.better not in ("lower", "higher"):
            raise ValueError(f"claim {self.id}: better must be 'lower' or 'higher', got {self.better!r}")
        if self.kind not in KINDS:
            raise ValueError(f"claim {self.id}: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.floor is not None and self.target is not None and self.floor != self.target and not self.floor_note:
            raise ValueError(f"claim {self.id}: a floor below the target needs a floor_note saying why")
        if self.book_floor is not None and not self.book_floor_note:
            raise ValueError(f"claim {self.id}: a book floor needs a book_floor_note saying how it was derived")
        if self.book_spread and (self.book_floor is None or not 0.25 < self.book_spread < 1):
            raise ValueError(
                f"claim {self.id}: book_spread (the figure's relative spread between book runs) is for a book floor whose "
                f"figure spreads by more than a quarter and less than twofold, got {self.book_spread}"
            )
        if self.book_floor is not None and self.floor is not None and self._looser(self.book_floor, self.floor):
            raise ValueError(
                f"claim {self.id}: book floor {self.book_floor:g} is looser than its ci floor {self.floor:g}; "
                "the book's own scale is held to at least what a ci run is"
            )

    def _looser(self, bar: float, than: float) -> bool:
        return bar > than if self.better == "lower" else bar < than

    def _meets(self, value: float, bar: float | None) -> bool | None:
        if bar is None or value is None:
            return None
        if self.better == "lower":
            return value < bar if self.strict else value <= bar
        return value > bar if self.strict else value >= bar

    def floor_at(self, profile: str | None = None) -> float | None:
        """The floor a figure measured at ``profile`` is held to: the book floor at the book
        profile where there is one, else the floor (the paper profile's runs included: the book
        has not measured their spread)."""
        return self.book_floor if profile == BOOK_PROFILE and self.book_floor is not None else self.floor

    def floor_held(self, value: float, profile: str | None = None) -> bool | None:
        return self._meets(value, self.floor_at(profile))

    def target_met(self, value: float) -> bool | None:
        return self._meets(value, self.target)

    def asserts(self, profile: str | None = None) -> str:
        """What a notebook's assertion of this claim checks at ``profile``: "target", "floor" or "nothing"."""
        floor = self.floor_at(profile)
        if floor is None:
            return "nothing"
        return "target" if floor == self.target else "floor"

    @property
    def op(self) -> str:
        """The comparison a figure must pass: ``<=``, ``<``, ``>=`` or ``>``."""
        return {("lower", False): "<=", ("lower", True): "<", ("higher", False): ">=", ("higher", True): ">"}[
            (self.better, self.strict)
        ]

    def bar_text(self) -> str:
        parts = []
        if self.target is not None:
            parts.append(f"target {self.op} {self.target:g}" + (f" ({self.target_source})" if self.target_source else ""))
        if self.floor is not None and self.floor != self.target:
            parts.append(f"floor {self.op} {self.floor:g}")
        if self.book_floor is not None:
            parts.append(f"book floor {self.op} {self.book_floor:g}")
        if self.bar_changed:
            parts.append(f"set after its figure was known: {self.bar_changed}")
        return "; ".join(parts)


def claim_files() -> list[Path]:
    """The registry's data files, chapters in order, then the benchmarks."""
    return sorted(CLAIMS_DIR.glob("*.yaml"))


def _read_claims(path: Path) -> list[Claim]:
    import yaml

    try:
        items = yaml.safe_load(path.read_text(encoding="utf-8")) or []
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({exc})") from None
    names = {f.name for f in dataclasses.fields(Claim)}
    out = []
    for k, item in enumerate(items):
        where = f"{path}: claim {k + 1}" + (f" ({item.get('id')})" if isinstance(item, dict) and item.get("id") else "")
        if not isinstance(item, dict):
            raise ValueError(f"{where}: a claim is a mapping of its fields, got {item!r}")
        unknown = sorted(set(item) - names)
        if unknown:
            raise ValueError(f"{where}: unknown fields {unknown} (a claim has {sorted(names)})")
        for bar in ("target", "floor", "book_floor"):
            if item.get(bar) is not None and not isinstance(item[bar], (int, float)):
                raise ValueError(f"{where}: its {bar} {item[bar]!r} is not a number (YAML reads 1e-9 as text: write 1.0e-9)")
        try:
            out.append(Claim(**item))
        except TypeError as exc:
            raise ValueError(f"{where}: {exc}") from None
    return out


@functools.cache
def registry() -> dict[str, Claim]:
    """Every registered claim by id, read from :func:`claim_files` once per process."""
    out: dict[str, Claim] = {}
    for path in claim_files():
        for c in _read_claims(path):
            if c.id in out:
                raise ValueError(f"{path}: claim {c.id!r} is registered twice")
            out[c.id] = c
    return out


def claim(claim_id: str) -> Claim:
    """The registered claim ``claim_id``; an unknown id is an error (every figure must be registered)."""
    try:
        return registry()[claim_id]
    except KeyError:
        raise KeyError(
            f"claim {claim_id!r} is not in the registry (ffksm_lite/book/claims/*.yaml); register it with its bars first"
        ) from None


@dataclass
class Verdict:
    claim: str
    value: float | None
    label: str = ""
    scale: str = ""  # what the figure was measured on (the results table's scale column)
    floor_held: bool | None = None
    target_met: bool | None = None
    asserts: str = "nothing"
    floor: float | None = None  # the floor it was held to (the book floor at the book profile)
    kind: str = "claim"
    profile: str | None = None  # the profile it was measured at

    def to_dict(self) -> dict:
        return asdict(self)

    def line(self) -> str:
        """One line a reader can take in: the figure and what it held."""
        said = {True: "held", False: "NOT held", None: None}
        parts = [f"floor {said[self.floor_held]}" if self.floor_held is not None else ""]
        parts.append(f"target {'met' if self.target_met else 'missed'}" if self.target_met is not None else "")
        value = "(none)" if self.value is None else f"{self.value:.4g}"
        verdict = ", ".join(p for p in parts if p) or "reported only"
        kind = " (check)" if self.kind == "check" else ""
        return f"{self.claim}{kind}{f' [{self.label}]' if self.label else ''} = {value}: {verdict}"

    def _repr_pretty_(self, printer, cycle: bool) -> None:
        """What a notebook cell ending in ``claims.check(...)`` shows (IPython's display hook)."""
        printer.text(self.line())


class ClaimFloorError(AssertionError):
    """A chapter's figure fell below the floor its claim asserts."""


@dataclass
class ClaimChecks:
    """A chapter's claims: each figure checked against its claim's floor and target.

    ``check`` records a figure; ``assert_floors`` raises :class:`ClaimFloorError` naming every
    figure below its floor (the chapter's assertions), and ``to_list`` goes into the chapter's
    metrics so that the results table and the run summary can say which floors held and which
    targets were met. ``profile``: the profile the chapter runs at, which picks the floors
    (:meth:`Claim.floor_at`).
    """

    chapter: str
    profile: str | None = None
    verdicts: list[Verdict] = field(default_factory=list)

    def check(self, claim_id: str, value, label: str = "", scale: str = "") -> Verdict:
        """Record ``value`` (a number or a bool; None: not measured, which misses any floor) for the claim."""
        c, p = claim(claim_id), self.profile
        v = None if value is None else float(value)
        floor = c.floor_at(p)
        verdict = Verdict(
            claim_id,
            v,
            label,
            scale,
            c.floor_held(v, p) if v is not None else (False if floor is not None else None),
            c.target_met(v) if v is not None else None,
            c.asserts(p),
            floor,
            c.kind,
            p,
        )
        self.verdicts.append(verdict)
        return verdict

    def failures(self) -> list[Verdict]:
        return [v for v in self.verdicts if v.floor_held is False]

    def assert_floors(self) -> None:
        bad = self.failures()
        if bad:
            lines = [
                f"{v.claim}{f' [{v.label}]' if v.label else ''} = {v.value} misses its "
                f"{'book floor' if v.floor != claim(v.claim).floor else 'floor'} {claim(v.claim).op} {v.floor:g} "
                f"({claim(v.claim).bar_text()})"
                for v in bad
            ]
            raise ClaimFloorError(f"{self.chapter}: " + "; ".join(lines))

    def summary(self) -> str:
        """One line per figure: value, floor held, target met."""

        def mark(x):
            return "-" if x is None else ("yes" if x else "NO")

        return "\n".join(
            f"{v.claim}{f' [{v.label}]' if v.label else ''}: {v.value:.4g}  floor held: {mark(v.floor_held)}  "
            f"target met: {mark(v.target_met)}"
            if v.value is not None
            else f"{v.claim}: no value"
            for v in self.verdicts
        )

    def to_list(self) -> list[dict]:
        return [v.to_dict() for v in self.verdicts]

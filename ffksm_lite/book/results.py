"""The results table: every figure the book reports, beside its claim's bars, from measured files.

Rows come from measured files only, never typed by hand: the chapters' metrics of a run folder
(``runs/book/metrics/*.json``, written by the notebooks; the book's published run is recorded in
``book/results/``), the shipped checkpoints' ``metrics.json`` and the rows the benchmarks' records
carry (``benchmarks/results/*.json``, in one format: ``benchmarks/results_format.py``). Every row is an
entry of the claims registry (:mod:`ffksm_lite.book.claims`: the paper's figure and its source, the
target, the floor the notebooks assert); the table says for each row whether its floor held and
whether its target is met, decided here from the numbers. A row measured with other package code
than this checkout's (or before the book recorded its code) is marked stale.

The book's results page, the README's headline (:mod:`ffksm_lite.book.pages`) and the run summary
of ``reproduce`` are all this table.

No chapter explains it: the book's results page and the README's headline are its output.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ffksm_lite.book.claims import claim
from ffksm_lite.book.fingerprint import modules_changed
from ffksm_lite.paths import measurements_dir, repository_root
from ffksm_lite.selfmodel.query import RayRead
from ffksm_lite.selfmodel.shipped import ShippedMetrics

__all__ = ["Row", "rows", "table", "HEADER", "machine_name"]

HEADER = ("claim", "paper (source)", "bars", "this book", "floor held?", "target met?", "scale", "machine, date", "source")


@dataclass
class Row:
    """One figure: the registered claim it measures, its value(s) and where it was measured.

    ``values`` maps each claim the row is judged on to its figure (one claim for most rows; a
    variant that must meet two bars, such as a query that is fast and exact, has two): the floor
    held and the target met only if they are for all of them. ``profile``: the profile the figure
    was measured at, which picks its floor (the book floor at the book profile).
    """

    claim: str
    text: str  # the figure as the table shows it
    values: dict[str, float | None]
    scale: str
    where: str
    source: str
    label: str = ""
    stale: bool = False
    profile: str | None = None

    @property
    def kind(self) -> str:
        """ "claim", or "check" (true by construction; listed apart)."""
        return claim(self.claim).kind

    def verdicts(self) -> tuple[bool | None, bool | None]:
        """(floor held, target met) over the row's claims; a missing figure misses its bars."""
        p = self.profile
        floors = [v is not None and claim(c).floor_held(v, p) for c, v in self.values.items() if claim(c).floor_at(p) is not None]
        targets = [v is not None and claim(c).target_met(v) for c, v in self.values.items() if claim(c).target is not None]
        return (all(floors) if floors else None), (all(targets) if targets else None)

    def cells(self) -> list[str]:
        c = claim(self.claim)
        shown = c.paper_source and c.paper != "(not reported)" and c.paper_source not in c.paper
        paper = c.paper + (f" ({c.paper_source})" if shown else "")
        bars = (
            "; ".join(claim(k).bar_text() or "reported only" for k in self.values)
            if len(self.values) > 1
            else (c.bar_text() or "reported only")
        )
        floor, target = self.verdicts()
        book = ("**stale** (older code): " if self.stale else "") + self.text
        cells = [
            c.text + (f", {self.label}" if self.label else ""),
            paper,
            bars,
            book,
            _status(floor),
            _status(target),
            self.scale,
            self.where,
            self.source,
        ]
        return [x.replace("|", "\\|") for x in cells]  # a bare | would split a Markdown table cell

    def to_dict(self) -> dict:
        floor, target = self.verdicts()
        return {
            "claim": self.claim,
            "label": self.label,
            "values": self.values,
            "text": self.text,
            "floor_held": floor,
            "target_met": target,
            "scale": self.scale,
            "where": self.where,
            "source": self.source,
            "stale": self.stale,
            "profile": self.profile,
            "kind": self.kind,
        }


#: the module that makes and scores the shipped models (``ship``, ``score_shipped``)
SHIPPED_CODE = "ffksm_lite.selfmodel.ship"
#: the profile the shipped models' figures are judged at: their recipes are the book's own
SHIPPED_PROFILE = "book"


def _stale(code: dict | None, root: Path, judged: set[str] | None = None) -> bool:
    """Measured with other code: a package module the measurement imported differs now, or was
    edited while it ran, or no code was recorded. ``judged``: only these modules (paths) of the
    record count; the others were imported by the process but cannot change the figure."""
    code = code or {}
    modules, edited = code.get("modules"), code.get("edited_during_run") or []
    if judged is not None:
        modules = {p: sha for p, sha in (modules or {}).items() if p.partition("#")[0] in judged}
        edited = [p for p in edited if p.partition("#")[0] in judged]
    return bool(edited) or bool(modules_changed(modules, root))


def shipped_code(root: Path) -> set[str]:
    """The package modules whose code makes the shipped models' figures: :data:`SHIPPED_CODE` and
    what it imports, transitively (:func:`~ffksm_lite.book.fingerprint.imported_modules`, its imports
    inside functions included), as a chapter's figures are judged by the modules its code imports.

    The shipped models were trained and scored through the command line (``ship NAME
    [--rescore]``), whose process also imported the command line itself (``__main__``, ``cli``,
    ``profiles`` for its options), the HTML book's builder and the rig's command line: their
    records list those modules too, but the command line only passes folders to ``ship`` (the
    recipes live in ``ffksm_lite.selfmodel.shipped``), so an edit of them leaves the shipped figures
    current. Only the scoring's record is judged: a re-score renews the rows.
    """
    from ffksm_lite.book.fingerprint import imported_modules

    return set(imported_modules(SHIPPED_CODE, root, cells=[f"import {SHIPPED_CODE}"]))


def chapter_code(root: Path, chapter: str) -> set[str] | None:
    """What a chapter's figures are judged by: its own code cells and the package modules they
    import, transitively (:func:`~ffksm_lite.book.fingerprint.imported_modules`, the modules its
    content hash covers), not every module its kernel happened to load; None (every recorded
    module counts) where the chapter's source is not in ``root``."""
    from ffksm_lite.book.fingerprint import imported_modules

    source = root / "notebooks" / f"{chapter}.py"
    if not source.exists():
        return None
    return {f"notebooks/{chapter}.py", *imported_modules(source, root)}


def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def rows(run: Path | list[Path], root: Path | None = None, shipped: bool = True, kind: str = "claim") -> list[list[str]]:
    """The cells of every row of ``kind`` ("claim" or "check"), in the table's column order
    (:data:`HEADER`); a chapter's metrics come from the first of the run folders ``run`` that has
    them. ``shipped=False`` leaves out the shipped models' rows (a README that shows them in a
    table of their own)."""
    return [r.cells() for r in all_rows(run, root, shipped) if r.kind == kind]


def all_rows(run: Path | list[Path], root: Path | None = None, shipped: bool = True) -> list[Row]:
    root = root or repository_root()
    runs = [Path(r) for r in run] if isinstance(run, list) else [Path(run)]
    return [
        *chapter_rows(runs, ("01", "02"), root),
        *(shipped_rows(root) if shipped else []),
        *benchmark_rows(root),
        *chapter_rows(runs, tuple(f"{k:02d}" for k in range(3, 100)), root),  # every later chapter, 10 included
    ]


def _chapter_records(runs: list[Path], prefixes: tuple[str, ...]) -> list[dict]:
    """The chapters' metrics records whose names start with one of ``prefixes``, each from the first run folder that has it."""
    seen, out = set(), []
    for run in runs:
        for f in sorted((run / "metrics").glob("*.json")) if (run / "metrics").is_dir() else []:
            if f.stem[:2] in prefixes and f.stem not in seen:
                seen.add(f.stem)
                out.append(json.loads(f.read_text()))
    return sorted(out, key=lambda r: r["chapter"])


def _fmt(value: float | None) -> str:
    if value is None:
        return "(none)"
    return f"{value:.4g}" if abs(value) < 1000 else f"{value:.0f}"


def machine_name(machine: dict) -> str:
    """The CPU's name, and its family and model where the record has them: "AMD EPYC (family 26
    model 2)". Records from before :func:`~ffksm_lite.provenance.machine_info` read them give the name."""
    ident = machine.get("cpu_identity") or {}
    if ident.get("family") is None:
        return machine["cpu"]
    return f"{machine['cpu']} (family {ident['family']} model {ident.get('model')})"


def chapter_rows(runs: list[Path], prefixes: tuple[str, ...], root: Path | None = None) -> list[Row]:
    """One row per claim a chapter checked (its metrics' ``claims``), in the order it checked them."""
    root = root or repository_root()
    out = []
    for rec in _chapter_records(runs, prefixes):
        where = f"{machine_name(rec['machine'])}, {rec['date_utc'][:10]}"
        stale = _stale(rec.get("code"), root, chapter_code(root, rec["chapter"]))
        profile = rec["metrics"].get("profile", "?")
        for v in rec.get("claims", []):
            out.append(
                Row(
                    v["claim"],
                    _fmt(v["value"]),
                    {v["claim"]: v["value"]},
                    v.get("scale") or profile,
                    where,
                    rec["chapter"],
                    v.get("label", ""),
                    stale,
                    profile,
                )
            )
    return out


def shipped_rows(root: Path | None = None) -> list[Row]:
    """Rows from the shipped checkpoints' metrics.json (``python -m ffksm_lite ship NAME [--rescore]``),
    read into fields (:class:`~ffksm_lite.selfmodel.shipped.ShippedMetrics`): a missing entry fails here, naming it."""
    root = root or repository_root()
    out, judged = [], shipped_code(root)
    for name in ("arm2_body", "arm1_body", "arm2_ee"):
        path = root / "data" / "checkpoints" / name / "metrics.json"
        if not path.exists():
            continue
        m = ShippedMetrics.read(path)
        if m.scored is None:
            continue
        r, mse, scored, ov = m.recipe, m.mse, m.scored, m.overlap
        where, src = f"{machine_name(scored['machine'])}, {scored['date_utc'][:10]}", f"data/checkpoints/{name}/metrics.json"
        stale = _stale(scored.get("code"), root, judged)
        trained = (
            f"trained on {int(round(r.train_samples * 5 / 6 * 0.8))} images, {r.steps} steps, seed {r.init_seed}, "
            f"in {m.train_minutes:.0f} min ({_trained_where(path)})"
        )
        fresh = (
            f"{mse.OM.n} off-grid poses (nearest training pose {ov.min_deg:.1f} deg at least, median "
            f"{ov.median_deg:.1f} deg); {trained}"
        )

        def row(cid, text, value, scale=fresh, label=name, values=None, where=where, src=src, stale=stale):
            out.append(Row(cid, text, values or {cid: value}, scale, where, src, label, stale, SHIPPED_PROFILE))

        row("test_overlap", f"{ov.within_tol} of {ov.n_test}", ov.within_tol)
        if r.target == "body":
            ex = mse.exact
            own = "" if name == "arm2_body" else "_other_arm"  # the paper's 0.0046 is Arm 2's
            row(
                "om_mse_exact" + own,
                f"{ex.OM.mean:.5f} +- {ex.OM.sd:.4f} ({ex.OM_over_NN:.2f} x NN {ex.NN.mean:.4f})",
                ex.OM.mean,
            )
            row("om_mse" + own, f"{mse.OM.mean:.5f} +- {mse.OM.sd:.4f}", mse.OM.mean)
            row("om_over_nn", f"{mse.OM_over_NN:.2f} (NN {mse.NN.mean:.4f})", mse.OM_over_NN)
            row("om_over_nn_exact", f"{ex.OM_over_NN:.2f}", ex.OM_over_NN)
            if name == "arm2_body":
                for cid, k in (("nn_mse", "NN"), ("rs_mse", "RS"), ("black_mse", "black")):
                    seg, exact = getattr(mse, k), getattr(ex, k)
                    row(cid, f"{seg.mean:.4f} +- {seg.sd:.4f} (exact masks {exact.mean:.4f})", seg.mean)
            row("silhouette_iou", f"{mse.OM_iou.mean:.3f} (exact masks {ex.OM_iou.mean:.3f})", mse.OM_iou.mean)
            ps = m.mse_paper_split
            if ps:
                split = f"the paper's protocol: {ps.OM.n} test-split poses of the training run; {trained}"
                label = f"{name}, paper's split"
                row(
                    "om_mse" + own,
                    f"{ps.OM.mean:.5f} +- {ps.OM.sd:.4f} (exact masks {ps.exact.OM.mean:.5f})",
                    ps.OM.mean,
                    split,
                    label,
                )
                row("om_over_nn", f"{ps.OM_over_NN:.2f} (NN {ps.NN.mean:.4f})", ps.OM_over_NN, split, label)
        else:
            row("ee_mse", f"{mse.OM.mean:.5f} (NN {mse.NN.mean:.5f}; exact masks {mse.exact.OM.mean:.5f})", mse.OM.mean)
        d3 = m.body_3d
        row(
            "voxel_iou" if r.target == "body" else "voxel_iou_ee",
            f"{d3.voxel_iou.mean:.3f} +- {d3.voxel_iou.sd:.3f}; Chamfer median {d3.chamfer_median_mm:.1f} mm",
            d3.voxel_iou.mean,
            f"{d3.voxel_iou.n} off-grid poses, threshold {d3.threshold:g} (chosen on validation)",
        )
        ray = m.body_3d_ray
        if ray is not None and r.target == "body":
            read = RayRead(**ray.ray_read)
            row(
                "voxel_iou_per_ray",
                f"{ray.voxel_iou.mean:.3f} +- {ray.voxel_iou.sd:.3f}; Chamfer median {ray.chamfer_median_mm:.1f} mm",
                ray.voxel_iou.mean,
                f"{ray.voxel_iou.n} off-grid poses, {read.label()} (chosen on validation)",
            )
        e = m.ee_error_mm
        if e and e.median is not None:
            row("ee_error_median_mm", f"{e.median:.1f} mm", e.median, f"{e.n} off-grid poses")
            row("ee_error_p90_mm", f"{e.p90:.1f} mm", e.p90, f"{e.n} off-grid poses")
        if name == "arm2_body":
            row("model_size_kb", f"{m.size_bytes / 1000:.0f} KB ({m.n_parameters} float32 parameters)", m.size_bytes / 1000, "")
    return out


def _trained_where(path: Path) -> str:
    """Where and when a shipped model was trained (its record's ``trained`` provenance), apart from
    where it was scored (the row's machine column), and whether its code changed during the run."""
    trained = (_load(path) or {}).get("trained") or {}
    machine, date = trained.get("machine") or {}, str(trained.get("date_utc", "?"))[:10]
    edited = (trained.get("code") or {}).get("edited_during_run") or []
    where = f"{machine_name(machine)}, {date}" if machine else f"machine not recorded, {date}"
    return where + (f", {len(edited)} modules edited during the training" if edited else "")


def benchmark_rows(root: Path | None = None) -> list[Row]:
    """The rows every benchmark's record carries (``benchmarks/results/*.json``, the format of
    ``benchmarks/results_format.py``: each row a claim, the figure as shown, the values judged, the
    scale and the variant), in the records' name order; the table knows no benchmark by name."""
    root = root or repository_root()
    out = []
    for path in sorted(measurements_dir(root).glob("*.json")):
        record = _load(path)
        if not isinstance(record, dict) or not record.get("rows"):
            continue
        where, stale = bench_where(record), _stale(record.get("code"), root)
        source = f"benchmarks/{record.get('benchmark', path.stem)}.py"
        for r in record["rows"]:
            out.append(Row(r["claim"], r["text"], r["values"], r.get("scale", ""), where, source, r.get("label", ""), stale))
    return out


def bench_where(record: dict) -> str:
    """The machine, cores and threads a benchmark's record was measured with, and its date."""
    m = record.get("machine") or {}
    threads = f", {record['torch_threads']} threads" if "torch_threads" in record else ""
    return f"{machine_name(m)} ({m.get('cores', '?')} cores{threads}), {str(record.get('date_utc', '?'))[:10]}"


def _status(met) -> str:
    if met is None:
        return ""
    return "yes" if met else "**no**"


def table(run, root: Path | None = None, shipped: bool = True, kind: str = "claim") -> str:
    """The rows of ``kind`` as a Markdown table (``shipped``, ``kind``: as in :func:`rows`)."""
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in rows(run, root, shipped, kind)]
    if len(lines) == 2:
        lines.append("| (no results yet: run `./dev book` and the benchmarks) |" + " |" * (len(HEADER) - 1))
    return "\n".join(lines)

"""Regenerate the README's results table from measured figures (never typed by hand).

Reads the chapters' metrics of a run folder (``runs/book/metrics/*.json`` by default, written by
the notebooks) and the benchmarks' results (``benchmarks/results/*.json``), and rewrites the
block between ``<!-- results:begin -->`` and ``<!-- results:end -->`` in README.md.

    ./dev run python benchmarks/update_readme.py [--run runs/book]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ffksm_lite.io import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def rows(run: Path) -> list[list[str]]:
    out = []
    seg = _load(run / "metrics" / "02_segmentation.json")
    if seg:
        m, where = seg["metrics"], f"{seg['machine']['cpu']}, {seg['date_utc'][:10]}"
        for r in m["iou"]:
            if r["background"] != "median_unpainted" and r["robot"] != "arm2":
                continue
            label = "paper's literal median" if r["background"] == "median" else "robust median (default)"
            out.append([f"segmentation body IoU, {r['robot']}, {label}", ">= 0.95 (target)", f"{r['body IoU']:.3f}",
                        f"{m['profile']}, {m['frames_per_robot']} frames", where, "02_segmentation"])
            if r["robot"] in ("arm2", "arm3") and r["background"] == "median_unpainted":
                out.append([f"segmentation end-effector IoU, {r['robot']}", ">= 0.90 (target)", f"{r['end-effector IoU']:.3f}",
                            f"{m['profile']}, {m['frames_per_robot']} frames", where, "02_segmentation"])
    col = _load(run / "metrics" / "01_data_collection.json")
    if col:
        m = col["metrics"]
        out.append(["babbling: commands dropped as collisions", "(not reported)",
                    f"{m['collisions']} of {m['commands']} ({m['collisions'] / m['commands']:.1%})",
                    f"{m['profile']}, {m['samples']} samples", f"{col['machine']['cpu']}, {col['date_utc'][:10]}", "01_data_collection"])
    evaluated = []
    for name, label in (("selfmodel_arm2_paper.json", "paper protocol"), ("selfmodel_arm2_book.json", "book data")):
        ev = _load(ROOT / "benchmarks" / "results" / name)
        if not ev:
            continue
        evaluated.append(ev)
        scale = (f"{label}: {ev['train_images']} train images, {ev['steps']} steps in {ev['train_minutes']:.0f} min, "
                 f"{ev['OM']['n']} test images")
        where, src = f"{ev['machine']['cpu']}, {ev['date_utc'][:10]}", f"benchmarks/results/{name}"
        out.append(["test MSE, arm2 whole body: OM", "0.0046 (paper); <= 0.52 x NN (required)",
                    f"{ev['OM']['mean']:.4f} +- {ev['OM']['sd']:.4f} ({ev['OM_over_NN']:.2f} x NN)", scale, where, src])
        for k, ref in (("NN", "0.0102"), ("RS", "0.032"), ("black", "0.0227")):
            out.append([f"test MSE, arm2 whole body: {k}", f"{ref} (authors' code and robot, measured here)", f"{ev[k]['mean']:.4f} +- {ev[k]['sd']:.4f}", scale, where, src])
    if evaluated:
        ev = evaluated[0]
        out.append(["model size", "333 KB", f"{ev['size_bytes'] / 1000:.0f} KB ({ev['n_parameters']} float32 parameters)", "", "", "ffksm_lite.model"])
    bench = _load(ROOT / "benchmarks" / "results" / "collect_speed.json")
    if bench:
        where = f"{bench['machine']['cpu']} ({bench['machine']['cores']} cores), {bench['date_utc'][:10]}"
        for e in bench["end_to_end"]:
            out.append([f"collect speed at 100x100, {e['workers']} worker(s)", "authors' loop: 50-75 images/s here; aim 4x",
                        f"{e['samples_per_s']:.0f} samples/s", f"{e['samples']} samples", where, "benchmarks/collect_speed.py"])
    return out


def table(run: Path) -> str:
    lines = ["| claim | paper / target | this book | scale | machine, date | source |", "|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows(run)]
    if len(lines) == 2:
        lines.append("| (no results yet: run `./dev book` and the benchmarks) | | | | | |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, default=ROOT / "runs" / "book")
    args = ap.parse_args()
    readme = ROOT / "README.md"
    text = readme.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{readme} lacks the {BEGIN} ... {END} markers")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    atomic_write_text(readme, f"{head}{BEGIN}\n{table(args.run)}\n{END}{tail}")
    print(table(args.run))


if __name__ == "__main__":
    main()

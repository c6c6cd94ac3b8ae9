"""The results table: every quantitative claim of the paper beside this book's measured figure.

Rows come from measured files only, never typed by hand: the chapters' metrics of a run folder
(``runs/book/metrics/*.json``, written by the notebooks), the shipped checkpoints'
``metrics.json`` and the benchmarks' results (``benchmarks/results/*.json``). Each row says its
scale, the machine and date, its source, and whether the figure meets its target (``met`` /
``not met``, decided here from the numbers; blank where the paper states no target).

The README's table (``benchmarks/update_readme.py``), the book's results page and the run summary
of ``reproduce`` are all this table.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["rows", "table", "HEADER"]

ROOT = Path(__file__).resolve().parents[1]
HEADER = ("claim", "paper / target", "this book", "met?", "scale", "machine, date", "source")


def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


class _Chapters:
    """Run folders searched in order: a chapter's metrics come from the first folder that has them."""

    def __init__(self, runs: list[Path]):
        self.runs = runs

    def __truediv__(self, name: str) -> "_Chapters":
        return _Lookup(self.runs, [name])


class _Lookup(_Chapters):
    def __init__(self, runs, parts):
        super().__init__(runs)
        self.parts = parts

    def __truediv__(self, name: str) -> "_Lookup":
        return _Lookup(self.runs, [*self.parts, name])

    def exists(self) -> bool:
        return any(r.joinpath(*self.parts).exists() for r in self.runs)

    def read_text(self) -> str:
        return next(r.joinpath(*self.parts) for r in self.runs if r.joinpath(*self.parts).exists()).read_text()


def rows(run: Path | list[Path], root: Path = ROOT) -> list[list[str]]:
    """Every row, in the table's column order (:data:`HEADER`); a chapter's metrics come from the
    first of the run folders ``run`` that has them."""
    return [_ordered(r) for r in _rows([Path(r) for r in run] if isinstance(run, list) else [Path(run)], root)]


def _rows(runs: list[Path], root: Path) -> list[list]:
    out = []
    run = _Chapters(runs)
    seg = _load(run / "metrics" / "02_segmentation.json")
    if seg:
        m, where = seg["metrics"], f"{seg['machine']['cpu']}, {seg['date_utc'][:10]}"
        for r in m["iou"]:
            if r["background"] != "median_unpainted" and r["robot"] != "arm2":
                continue
            label = "paper's literal median" if r["background"] == "median" else "robust median (default)"
            out.append([f"segmentation body IoU, {r['robot']}, {label}", ">= 0.95 (target)", f"{r['body IoU']:.3f}",
                        f"{m['profile']}, {m['frames_per_robot']} frames", where, "02_segmentation", r["body IoU"] >= 0.95])
            if r["robot"] in ("arm2", "arm3") and r["background"] == "median_unpainted":
                out.append([f"segmentation end-effector IoU, {r['robot']}", ">= 0.90 (target)", f"{r['end-effector IoU']:.3f}",
                            f"{m['profile']}, {m['frames_per_robot']} frames", where, "02_segmentation", r["end-effector IoU"] >= 0.90])
    col = _load(run / "metrics" / "01_data_collection.json")
    if col:
        m = col["metrics"]
        out.append(["babbling: commands dropped as collisions", "(not reported)",
                    f"{m['collisions']} of {m['commands']} ({m['collisions'] / m['commands']:.1%})",
                    f"{m['profile']}, {m['samples']} samples", f"{col['machine']['cpu']}, {col['date_utc'][:10]}", "01_data_collection"])
    out += shipped_rows(root)
    vq = _load(root / "benchmarks" / "results" / "volume_query.json")
    if vq:
        where = f"{vq['machine']['cpu']} ({vq['machine']['cores']} cores, {vq['torch_threads']} threads), {vq['date_utc'][:10]}"
        sec = vq["seconds_median"]
        out.append(["100x100x64 volume query", "0.3 s (paper, RTX 3090); <= 0.1 s on 2 CPU cores (target)",
                    f"{sec['fast_bf16']:.3f} s coarse-to-fine bf16, {sec['fast_fp32']:.3f} s fp32; plain {sec['plain_fp32']:.2f} s",
                    f"{vq['poses']} random poses, {vq['model']}", where, "benchmarks/volume_query.py", sec["fast_bf16"] <= 0.1])
        out.append(["fast query = plain query (occupied points)", "identical (required)",
                    f"{vq['occupied_mismatch_points_total']['fast_fp32']} of {vq['poses'] * vq['occupied_points_mean']:.0f} occupied points differ (fp32)",
                    f"{vq['poses']} poses", where, "benchmarks/volume_query.py", vq["occupied_mismatch_points_total"]["fast_fp32"] == 0])
    cc = _load(root / "benchmarks" / "results" / "collision_check.json")
    if cc:
        where = f"{cc['machine']['cpu']} ({cc['machine']['cores']} cores, {cc['torch_threads']} threads), {cc['date_utc'][:10]}"
        v = cc["variants"]
        out.append(["self-model collision test (RRT)", "fast enough for RRT; < 30 s per problem (target)",
                    f"{v['coarse_to_fine_bf16']['configs_per_s']:.0f} configurations/s coarse-to-fine bf16, "
                    f"{v['coarse_to_fine_fp32']['configs_per_s']:.0f} fp32; every point {v['every_point_fp32']['configs_per_s']:.0f} fp32; "
                    f"{v['coarse_to_fine_bf16']['disagree_with_reference']} and {v['coarse_to_fine_fp32']['disagree_with_reference']} "
                    "disagree with every point fp32",
                    f"{cc['configs']} random configurations, book scene", where, "benchmarks/collision_check.py"])
    vw = _load(root / "benchmarks" / "results" / "viewer_update.json")
    if vw:
        where = f"{vw['machine']['cpu']} ({vw['machine']['cores']} cores, {vw['torch_threads']} threads), {vw['date_utc'][:10]}"
        med = vw["seconds_median"]
        out.append(["pose viewer: one slider update (chapter 5)", "(the authors' pybullet GUI demo; fast enough to drag)",
                    f"{1000 * med['view']:.0f} ms view + {1000 * med['draw']:.0f} ms redraw = {1000 * med['total']:.0f} ms median, "
                    f"max {1000 * vw['seconds_max']['total']:.0f} ms", f"{vw['poses']} random poses, {vw['model']}", where, "benchmarks/viewer_update.py"])
    out += chapter_rows(run)
    bench = _load(root / "benchmarks" / "results" / "collect_speed.json")
    if bench:
        where = f"{bench['machine']['cpu']} ({bench['machine']['cores']} cores), {bench['date_utc'][:10]}"
        for e in bench["end_to_end"]:
            out.append([f"collect speed at 100x100, {e['workers']} worker(s)", "authors' loop: 50-75 images/s here; aim 4x",
                        f"{e['samples_per_s']:.0f} samples/s", f"{e['samples']} samples", where, "benchmarks/collect_speed.py"])
    return out


def shipped_rows(root: Path = ROOT) -> list[list]:
    """Rows from the shipped checkpoints' metrics.json (written by `python -m ffksm_lite ship NAME`)."""
    out = []
    for name in ("arm2_body", "arm1_body", "arm2_ee"):
        m = _load(root / "data" / "checkpoints" / name / "metrics.json")
        if not m:
            continue
        r, mse = m["recipe"], m["mse"]
        where, src = f"{m['machine']['cpu']}, {m['date_utc'][:10]}", f"data/checkpoints/{name}/metrics.json"
        scale = (f"{r['train_samples']} samples ({int(round(r['train_samples'] * 5 / 6 * 0.8))} train), {r['steps']} steps in "
                 f"{m['train_minutes']:.0f} min training, {mse['OM']['n']} fresh test poses")
        if r["target"] == "body":
            paper = "0.0046 (paper); <= 0.52 x NN (required); <= 0.0046 and <= 0.45 x NN (target)" if name == "arm2_body" else "(Fig. 5)"
            status = None
            if name == "arm2_body":
                required, target = mse["OM_over_NN"] <= 0.52, mse["OM"]["mean"] <= 0.0046 and mse["OM_over_NN"] <= 0.45
                status = f"required: {_status(required)}; target: {_status(target)}"
            out.append([f"test MSE, {r['robot']} whole body: OM", paper,
                        f"{mse['OM']['mean']:.4f} +- {mse['OM']['sd']:.4f} ({mse['OM_over_NN']:.2f} x NN)", scale, where, src, status])
            for k, ref in (("NN", "0.0102"), ("RS", "0.032"), ("black", "0.0227")):
                ref = f"{ref} (authors' code and robot, measured here)" if name == "arm2_body" else "(Fig. 5)"
                out.append([f"test MSE, {r['robot']} whole body: {k}", ref, f"{mse[k]['mean']:.4f} +- {mse[k]['sd']:.4f}", scale, where, src])
            out.append([f"silhouette IoU, {r['robot']} whole body", "(not reported)", f"{mse['OM_iou']['mean']:.3f}", scale, where, src])
        else:
            out.append([f"test MSE, {r['robot']} end effector: OM (NN)", "(not reported)",
                        f"{mse['OM']['mean']:.5f} ({mse['NN']['mean']:.5f})", scale, where, src])
        d3 = m["3d"]
        out.append([f"3D voxel IoU, {name}", ">= 0.7 (target)" if r["target"] == "body" else "(not reported)",
                    f"{d3['voxel_iou']['mean']:.3f} +- {d3['voxel_iou']['sd']:.3f}; Chamfer median {d3['chamfer_mm']['median']:.1f} mm",
                    f"{d3['voxel_iou']['n']} fresh poses, threshold {d3['threshold']:g} (chosen on validation)", where, src,
                    d3["voxel_iou"]["mean"] >= 0.7 if r["target"] == "body" else None])
        if "ee_error_mm" in m and m["ee_error_mm"]["median"] is not None:
            e = m["ee_error_mm"]
            out.append(["end-effector error vs forward kinematics", "median <= 10 mm (target)",
                        f"median {e['median']:.1f} mm, p90 {e['p90']:.1f} mm", f"{e['n']} fresh poses", where, src, e["median"] <= 10.0])
        if name == "arm2_body":
            out.append(["model size", "333 KB", f"{m['size_bytes'] / 1000:.0f} KB ({m['n_parameters']} float32 parameters)", "", "",
                        "ffksm_lite.model", m["size_bytes"] <= 333_000])
    return out


def _chapter(run, name: str) -> tuple[dict | None, str | None]:
    """A chapter's metrics and its "machine, date" cell, or (None, None) if the run has none."""
    c = _load(run / "metrics" / f"{name}.json")
    return (c["metrics"], f"{c['machine']['cpu']}, {c['date_utc'][:10]}") if c else (None, None)


def chapter_rows(run) -> list[list]:
    """Rows from chapters 3, 4 and 6-8's metrics (training, renderers, IK spiral, planning, damage)."""
    out = []
    m, where = _chapter(run, "03_self_model")
    if m:
        out.append(["chapter 3 training run, arm2: test MSE OM (NN)", "(a laptop-scale run of the paper's model)",
                    f"{m['OM']['mean']:.4f} ({m['NN']['mean']:.4f}) = {m['OM_over_NN']:.2f} x NN, silhouette IoU {m['OM_iou']['mean']:.2f}",
                    f"{m['profile']}, {m['train_images']} train images, {m['steps']} steps in {m['train_minutes']:.1f} min, {m['OM']['n']} test images",
                    where, "03_self_model"])
        ab = m.get("tricks_ablation", [])
        if ab:
            out.append(["runs that collapse to all black without the restart trick", "(paper: restart when only black)",
                        f"{sum(r['collapsed'] for r in ab)} of {len(ab)} (crop start on and off)",
                        f"{m['profile']}, short runs, seeds {sorted({r['seed'] for r in ab})}", where, "03_self_model"])
    m, where = _chapter(run, "04_rendering_comparison")
    if m:
        r = m["renderers"]
        out.append(["renderers, same budget and seed: test MSE OM / VR / VR+AT", "VR and VR+AT: only black images (paper)",
                    f"{r['om']['mse']['mean']:.4f} / {r['vr']['mse']['mean']:.4f} / {r['vr_at']['mse']['mean']:.4f} "
                    f"(black {m['baselines']['black']['mean']:.4f})",
                    f"{m['profile']}, {m['steps']} steps, {m['test_images']} test images", where, "04_rendering_comparison",
                    "reproduced" if min(r["vr"]["mse"]["mean"], r["vr_at"]["mse"]["mean"]) >= 0.9 * m["baselines"]["black"]["mean"]
                    else "not reproduced: VR and VR+AT learn"])
    m, where = _chapter(run, "05_morphology_and_evaluation")
    if m:
        f = m["fresh_2d"]
        out.append(["shipped models re-scored on fresh poses: test MSE (recorded)", "(agree with the shipped metrics)",
                    "; ".join(f"{k} {v['mse']:.4f} ({v['recorded']:.4f})" for k, v in f.items()),
                    f"{m['profile']}, {next(iter(f.values()))['n']} fresh poses each", where, "05_morphology_and_evaluation",
                    all(abs(v["mse"] - v["recorded"]) <= 0.1 * v["recorded"] for v in f.values())])
        ee = m["end_effector"]
        out.append(["end-effector error on fresh poses", "median <= 10 mm (target)", f"median {ee['median_mm']:.1f} mm, p90 {ee['p90_mm']:.1f} mm",
                    f"{m['profile']}, {ee['n']} fresh poses", where, "05_morphology_and_evaluation", ee["median_mm"] <= 10.0])
    m, where = _chapter(run, "06_ik_spiral")
    if m:
        e = m["true_error_mm"]
        out.append(["spiral: true end-effector error", "median <= 5 mm, p90 <= 10 mm (target)",
                    f"median {e['median']:.1f} mm, p90 {e['p90']:.1f} mm, max {e['max']:.1f} mm", f"{m['profile']}, {m['points']} points",
                    where, "06_ik_spiral", e["median"] <= 5.0 and e["p90"] <= 10.0])
        out.append(["spiral: IK solve time", "< 2 min for 1000 points (target)", f"{m['solve_seconds']:.0f} s",
                    f"{m['profile']}, {m['points']} points", where, "06_ik_spiral", m["solve_seconds"] < 120.0 * m["points"] / 1000])
    m, where = _chapter(run, "07_rrt_planning")
    if m:
        c = m["collision_test"]
        scale = f"{m['profile']}, {m['problems']} problems, margin {m['margin_m']:g} m"
        out.append(["RRT: planned paths that collide on the true robot", "0 (required)", f"{m['planned_but_collided_on_robot']}", scale, where, "07_rrt_planning",
                    m["planned_but_collided_on_robot"] == 0])
        out.append(["RRT: success rate (verified in pybullet)", "(Fig. 3b shows one plan)", f"{m['success_rate']:.0%}", scale, where, "07_rrt_planning"])
        out.append(["RRT: planning time", "< 30 s per problem (target)", f"median {m['seconds_median']:.1f} s, max {m['seconds_max']:.1f} s",
                    scale, where, "07_rrt_planning", m["seconds_max"] < 30.0])
        out.append(["self-model collision test", "(not reported)",
                    f"{c['checks_per_s']:.0f} configurations/s; false alarms {c['false_alarm_rate']:.1%}, misses {c['miss_rate']:.1%}",
                    f"{c['configs']} random configurations", where, "07_rrt_planning"])
    m, where = _chapter(run, "08_damage_recovery")
    if m:
        d = m["detection"]
        other = ", ".join(f"{k} {v:.3f}" for k, v in d.get("stream_auc_by_score", {}).items() if k != d.get("score"))
        out.append(["damage detection ROC AUC", ">= 0.99 (target)", f"{d['auc']:.3f} with score {d.get('score', 'mse')} (delay {d['delay_frames']} frames, "
                    f"{d['false_alarms_before']} false alarms before)" + (f"; {other}" if other else ""), m["profile"], where, "08_damage_recovery",
                    d["auc"] >= 0.99])
        for n, r in m["recovery"].items():
            out.append([f"recovered MSE on the damaged arm, {n} samples", "<= 1.5 x undamaged with 100 samples (target)",
                        f"{r['test_mse']:.4f} = {r['ratio_to_undamaged']:.2f} x undamaged", m["profile"], where, "08_damage_recovery",
                        r["ratio_to_undamaged"] <= 1.5 if str(n) == "100" else None])
        sp = m["spiral_on_damaged_arm"]
        out.append(["spiral on the damaged arm: true error before / after recovery", "(Fig. 4: recovery re-enables planning)",
                    f"median {sp['before']['true_error_mm']['median']:.1f} / {sp['after']['true_error_mm']['median']:.1f} mm, "
                    f"p90 {sp['before']['true_error_mm']['p90']:.1f} / {sp['after']['true_error_mm']['p90']:.1f} mm",
                    f"{m['profile']}, end-effector model fine-tuned on {m['ee_finetune_samples']} samples", where, "08_damage_recovery"])
    m, where = _chapter(run, "09_real_robot")
    if m:
        rig = "emulated rig" if m["emulated"] else "real rig"
        seg = m.get("rig_segmentation_iou")
        out.append([f"babbling on the {rig} (LX bus servos through pyserial)",
                    "(the paper's real robot); segmentation body IoU >= 0.95 (chapter 2's target)" if seg else "(the paper's real robot)",
                    f"{m['rig_samples']} samples at {m['collect_samples_per_s']:.1f}/s; {m['rig_collisions']} of {m['rig_commands']} commands "
                    "dropped as collisions" + (f"; segmentation body IoU {seg['body']:.3f}, end effector {seg['ee']:.3f} vs the simulator" if seg else ""),
                    m["profile"], where, "09_real_robot", seg["body"] >= 0.95 if seg else None])
        sm = m["self_model"]
        truth = f", rendered silhouettes vs the simulator IoU {sm['iou_vs_truth']:.2f}" if "iou_vs_truth" in sm else ""
        out.append([f"self-model trained on the {rig}'s samples, scored on filmed poses: test MSE OM (NN)", "(OM beats NN, as in Fig. 5)",
                    f"{sm['OM']['mean']:.4f} ({sm['NN']['mean']:.4f}) = {sm['OM_over_NN']:.2f} x NN{truth}",
                    f"{m['profile']}, {sm['train_images']} train images, {sm['steps']} steps, {sm['OM']['n']} video poses", where, "09_real_robot",
                    sm["OM_over_NN"] < 1.0])
    return out


def _status(met) -> str:
    if met is None:
        return ""
    if isinstance(met, str):
        return met
    return "met" if met else "**not met**"


def _ordered(row: list) -> list[str]:
    """[claim, paper, book, scale, where, source(, met)] -> the table's column order."""
    claim, paper, book, scale, where, source = row[:6]
    return [claim, paper, book, _status(row[6] if len(row) > 6 else None), scale, where, source]


def table(run) -> str:
    """The rows as a Markdown table."""
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in rows(run)]
    if len(lines) == 2:
        lines.append("| (no results yet: run `./dev book` and the benchmarks) |" + " |" * (len(HEADER) - 1))
    return "\n".join(lines)

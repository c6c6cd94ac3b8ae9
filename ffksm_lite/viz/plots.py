"""Figures shared by the notebooks (matplotlib only; nothing here is needed headless).

Used by chapters 1 to 10 for their figures.
"""

from __future__ import annotations

import numpy as np

__all__ = ["show_images", "mask_comparison", "plot_joint_traces", "morphology_3d", "confusion_matrix", "estimates_vs_truth"]


def show_images(images, titles=None, ncols: int = 6, size: float = 2.0, cmap=None, suptitle: str | None = None):
    """A grid of images (RGB uint8 or masks); returns the figure."""
    import matplotlib.pyplot as plt

    n = len(images)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(size * ncols, size * nrows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for i, img in enumerate(images):
        ax = axes.ravel()[i]
        ax.imshow(img, cmap=cmap if np.asarray(img).ndim == 2 else None, interpolation="nearest")
        if titles is not None:
            ax.set_title(titles[i], fontsize=8)
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    return fig


def mask_comparison(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """An RGB image of two masks (H, W): both white, only predicted red, only true blue."""
    out = np.zeros(pred.shape + (3,), np.uint8)
    out[pred & truth] = (255, 255, 255)
    out[pred & ~truth] = (230, 40, 40)
    out[~pred & truth] = (40, 90, 255)
    return out


def plot_joint_traces(traces: dict, targets: dict, joint_names, tol_deg: float, timeout_s: float):
    """Joint angles over time for several moves: ``traces[label] = [(t, q_deg), ...]``."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(traces), figsize=(5.5 * len(traces), 3.2), squeeze=False)
    for ax, (label, trace) in zip(axes[0], traces.items(), strict=True):
        t = np.array([p[0] for p in trace])
        q = np.array([p[1] for p in trace])
        for j, name in enumerate(joint_names):
            (line,) = ax.plot(t, q[:, j], label=name)
            ax.axhspan(targets[label][j] - tol_deg, targets[label][j] + tol_deg, color=line.get_color(), alpha=0.15)
        ax.axvline(timeout_s, color="k", ls="--", lw=0.8)
        ax.set(title=label, xlabel="time since command (s)", ylabel="joint angle (deg)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def morphology_3d(ax, predicted_m: np.ndarray, true_m: np.ndarray, title: str = "", max_points: int = 4000, seed: int = 0):
    """Paper Fig. 2B style on a 3D axis: predicted occupied points (green) over the true body (black)."""
    rng = np.random.default_rng(seed)
    for pts, colour, size, alpha in ((true_m, "k", 1.0, 0.25), (predicted_m, "tab:green", 2.0, 0.6)):
        if len(pts) > max_points:
            pts = pts[rng.choice(len(pts), max_points, replace=False)]
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=size, c=colour, alpha=alpha, depthshade=False)
    ax.set(xlim=(-0.3, 0.3), ylim=(-0.3, 0.3), zlim=(0.0, 0.5), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax.set_box_aspect((1, 1, 0.83))
    ax.set_title(title, fontsize=8)
    return ax


def confusion_matrix(ax, rows: list[str], cols: list[str], counts: np.ndarray, title: str = ""):
    """Counts (truth rows, answer columns) as a shaded table with the count in every cell."""
    counts = np.asarray(counts)
    ax.imshow(counts, cmap="Blues", vmin=0, vmax=max(1, counts.max()))
    for (i, j), c in np.ndenumerate(counts):
        ax.text(j, i, str(c), ha="center", va="center", color="w" if c > counts.max() / 2 else "k", fontsize=8)
    ax.set_xticks(range(len(cols)), cols, rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.set(xlabel="answer", ylabel="damaged link (truth)", title=title)
    return ax


def estimates_vs_truth(ax, truth: np.ndarray, estimate: np.ndarray, kinds: list[str], unit: str, title: str = ""):
    """Estimated against true damage, one marker per kind, with the identity line."""
    truth, estimate = np.asarray(truth, float), np.asarray(estimate, float)
    for kind, marker in zip(sorted(set(kinds)), "os^vD", strict=False):
        sel = np.array([k == kind for k in kinds])
        ax.plot(truth[sel], estimate[sel], marker, ls="none", label=kind.replace("_", " "), alpha=0.8)
    if len(truth):
        lim = np.nanmax(np.abs(np.concatenate([truth, estimate]))) * 1.1
        ax.plot([-lim, lim], [-lim, lim], "k:", lw=0.8)
    ax.set(xlabel=f"true ({unit})", ylabel=f"estimated ({unit})", title=title)
    ax.legend(fontsize=7)
    return ax

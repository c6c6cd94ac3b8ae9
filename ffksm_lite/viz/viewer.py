"""The interactive self-model viewer: four joint sliders, the true and the predicted body.

The notebook counterpart of the authors' pybullet GUI demo. For the chosen joint angles it shows
the true silhouette (pybullet), the self-model's rendered silhouette (64 samples per ray) and the
predicted occupied points (green) over the true body (black) in 3D, from the fast volume query.
:class:`PoseViewer` does the work (``frame(q_deg)`` computes one view and times it; ``figure``
draws it), so it is testable headless; :meth:`PoseViewer.widget` wraps it in ipywidgets
sliders for JupyterLab. Executed headless (:func:`ffksm_lite.book.chapter.headless`: the tests,
``reproduce``, the HTML book) chapter 5 shows only the static figure of the starting pose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ffksm_lite.selfmodel.precision import use_bf16

__all__ = ["ViewerFrame", "PoseViewer"]


@dataclass(frozen=True)
class ViewerFrame:
    angles_deg: np.ndarray
    true_silhouette: np.ndarray  # (H, W) bool, pybullet
    predicted_silhouette: np.ndarray  # (H, W) float in [0, 1], the self-model's rendering
    predicted_points_m: np.ndarray  # (P, 3) occupied query points
    true_points_m: np.ndarray  # (Q, 3) points on the true body's surface
    seconds: dict  # time of each part of the update


class PoseViewer:
    """A shipped whole-body model (or any :class:`~ffksm_lite.selfmodel.view.SelfModel` with its robot)."""

    def __init__(
        self,
        model: str = "arm2_body",
        sm=None,
        robot=None,
        threshold: float | None = None,
        bf16: str = "auto",
        true_points: int = 2500,
        seed: int = 0,
    ):
        from ffksm_lite.robot.arms import load_robot
        from ffksm_lite.robot.body import RobotBody
        from ffksm_lite.robot.sim import SimBackend
        from ffksm_lite.selfmodel.shipped import load_shipped

        if sm is None:
            sm, metrics = load_shipped(model)
            robot = robot or load_robot(metrics["recipe"]["robot"])
            threshold = threshold if threshold is not None else metrics["occupancy_threshold"]["chosen"]
        if robot is None or threshold is None:
            raise ValueError("a model given directly needs its robot and its occupancy threshold")
        self.sm, self.robot, self.threshold = sm, robot, float(threshold)
        self.bf16 = use_bf16(bf16, sm.device)  # the policy (ffksm_lite.selfmodel.precision), resolved
        self.true_points, self._rng = true_points, np.random.default_rng(seed)
        self.body = RobotBody(robot)
        self.sim = SimBackend(robot)
        self.sim.connect()

    def close(self) -> None:
        self.sim.disconnect()

    def __enter__(self) -> PoseViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def frame(self, q_deg) -> ViewerFrame:
        """One view. The rendered silhouette is the OM sum along the rays of the same volume query
        that gives the 3D points (one pass of the network, bfloat16 where the CPU multiplies it natively); the true
        body is drawn as points sampled on its surface."""
        from ffksm_lite.selfmodel.query import VolumeConfig, volume_query

        q = np.clip(np.asarray(q_deg, dtype=float).reshape(4), self.robot.limits_deg[:, 0], self.robot.limits_deg[:, 1])
        t0 = time.perf_counter()
        self.sim.set_joints_deg(q)
        truth = self.sim.capture().ground_truth.body_mask
        t1 = time.perf_counter()
        v = volume_query(self.sm, q, VolumeConfig(threshold=self.threshold, bf16="on" if self.bf16 else "off"))
        pred = v.rendered().reshape(self.sm.image_shape)
        t2 = time.perf_counter()
        surface = self.body.sample_surface(np.radians(q), self.true_points, self._rng, self.robot.moving_links)
        t3 = time.perf_counter()
        return ViewerFrame(
            q,
            truth,
            pred,
            v.occupied_points(),
            surface,
            {"true_silhouette": t1 - t0, "volume_query_and_rendering": t2 - t1, "true_body": t3 - t2, "total": t3 - t0},
        )

    def figure(self, f: ViewerFrame, fig=None):
        """Draw a view; a new figure is a plain matplotlib Figure (not pyplot's, so a notebook shows
        it only where it is displayed)."""
        from matplotlib.figure import Figure

        from ffksm_lite.viz.plots import morphology_3d

        fig = fig or Figure(figsize=(11, 3.6))
        fig.clear()
        ax = fig.add_subplot(1, 3, 1)
        ax.imshow(f.true_silhouette, cmap="gray")
        ax.set_title("true silhouette (pybullet)", fontsize=9)
        ax.axis("off")
        ax = fig.add_subplot(1, 3, 2)
        ax.imshow(f.predicted_silhouette, cmap="gray", vmin=0, vmax=1)
        ax.set_title("self-model's rendering", fontsize=9)
        ax.axis("off")
        ax = fig.add_subplot(1, 3, 3, projection="3d")
        morphology_3d(ax, f.predicted_points_m, f.true_points_m, "predicted (green) over true (black)", max_points=2500)
        fig.suptitle(f"A = {np.round(f.angles_deg).astype(int)} deg; update {1000 * f.seconds['total']:.0f} ms", fontsize=9)
        return fig

    def widget(self, q0_deg=(0.0, 20.0, -30.0, 30.0)):
        """Sliders over the figure (redrawn as they move), starting at ``q0_deg``."""
        import ipywidgets as w
        from IPython.display import display

        lo, hi = self.robot.limits_deg[:, 0], self.robot.limits_deg[:, 1]
        sliders = [
            w.FloatSlider(
                value=float(v),
                min=float(a),
                max=float(b),
                step=1.0,
                description=f"A{k} (deg)",
                continuous_update=True,
                readout_format=".0f",
            )
            for k, (v, a, b) in enumerate(zip(q0_deg, lo, hi, strict=True))
        ]
        out = w.Output()
        fig = self.figure(self.frame(q0_deg))

        def redraw(_=None):
            with out:
                out.clear_output(wait=True)
                display(self.figure(self.frame([s.value for s in sliders]), fig))

        for s in sliders:
            s.observe(redraw, names="value")
        redraw()
        return w.VBox([w.HBox(sliders[:2]), w.HBox(sliders[2:]), out])

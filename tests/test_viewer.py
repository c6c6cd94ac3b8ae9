"""The pose viewer: one update shows the true and predicted body of the shipped model, and the sliders drive it."""

import numpy as np

from ffksm_lite.collection.segment import mask_iou
from ffksm_lite.viz.viewer import PoseViewer


def test_a_viewer_update_matches_the_true_body_and_the_sliders_redraw():
    with PoseViewer("arm2_body") as viewer:
        f = viewer.frame([10.0, 30.0, -20.0, 40.0])
        assert f.true_silhouette.shape == f.predicted_silhouette.shape == (100, 100)
        assert mask_iou(f.predicted_silhouette[None] > 0.5, f.true_silhouette[None])[0] > 0.5
        assert len(f.predicted_points_m) > 100 and len(f.true_points_m) > 100
        assert set(f.seconds) >= {"volume_query_and_rendering", "total"}
        seen, frame = [], viewer.frame
        viewer.frame = lambda q: seen.append(np.asarray(q, dtype=float)) or frame(q)
        box = viewer.widget()
        box.children[0].children[0].value = 25.0  # what a drag does: the observer redraws with the new angles
        np.testing.assert_allclose(seen[-1], [25.0, 20.0, -30.0, 30.0])

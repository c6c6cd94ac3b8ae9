"""The self-model's pieces against closed forms, numpy references and finite differences."""

import numpy as np
import pytest
import torch

from ffksm_lite.robot import transforms as tf
from ffksm_lite.robot.camera import look_at
from ffksm_lite.selfmodel.model import FFKSM, ModelConfig, positional_encoding
from ffksm_lite.selfmodel.rays import RayGrid, sample_along, world_to_virtual_torch
from ffksm_lite.selfmodel.render import render_om, render_om_clip, render_vr, render_vr_at
from ffksm_lite.selfmodel.view import SelfModel, ViewGeometry


def test_positional_encoding_dimensions_as_in_the_paper():
    assert positional_encoding(torch.zeros(7, 3), 5).shape == (7, 33)
    assert positional_encoding(torch.zeros(7, 2), 5).shape == (7, 22)
    e = positional_encoding(torch.tensor([[0.25]]), 2)
    np.testing.assert_allclose(
        e.numpy(), [[0.25, np.sin(np.pi / 4), np.sin(np.pi / 2), np.cos(np.pi / 4), np.cos(np.pi / 2)]], atol=1e-6
    )


def test_model_size_is_within_the_papers_333_kb():
    m = FFKSM(ModelConfig(reach_m=0.36))
    assert m.size_bytes() <= 333_000
    assert m.n_parameters() == sum(p.numel() for p in m.parameters())


def test_per_image_kinematic_features_equal_the_plain_forward_pass():
    torch.manual_seed(0)
    m = FFKSM(ModelConfig(reach_m=0.36))
    X = torch.randn(3, 50, 3) * 0.2
    a23 = torch.randn(3, 2)
    vis_fast, raw_fast = m.points(X, m.image_bias(a23))
    vis, raw = m(X.reshape(-1, 3), a23[:, None, :].expand(3, 50, 2).reshape(-1, 2))
    torch.testing.assert_close(vis_fast.reshape(-1), vis, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(raw_fast.reshape(-1), raw, atol=1e-5, rtol=1e-5)


def test_torch_virtual_frame_equals_the_numpy_reference(rng):
    yaw_axis, pitch_axis = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    J = np.array([0.0, 0.0, 0.1])
    angles = rng.uniform(-1.5, 1.5, (4, 4))
    X = rng.normal(size=(4, 20, 3)) * 0.3
    got = world_to_virtual_torch(
        torch.tensor(X), torch.tensor(angles), torch.tensor(J), torch.tensor(yaw_axis), torch.tensor(pitch_axis)
    )
    for b in range(4):
        ref = tf.world_to_virtual(X[b], angles[b, 0], angles[b, 1], J, yaw_axis, pitch_axis)
        np.testing.assert_allclose(got[b].numpy(), ref, atol=1e-12)


def test_renderers_closed_forms():
    M, dt_ref = 64, 0.01
    vis = torch.full((2, M), 0.5)
    raw = torch.full((2, M), 0.7)
    dt = torch.full((2,), dt_ref)
    d = 1 - np.exp(-0.7)
    np.testing.assert_allclose(render_om(vis, raw, dt, dt_ref).numpy(), [M * 0.5 * d] * 2, rtol=1e-6)
    np.testing.assert_allclose(render_vr(vis, raw, dt, dt_ref).numpy(), [M * d] * 2, rtol=1e-6)
    # NeRF compositing of a constant density over the whole ray: 1 - exp(-sigma L / dt_ref)
    np.testing.assert_allclose(render_vr_at(vis, raw, dt, dt_ref).numpy(), [1 - np.exp(-0.7 * M)] * 2, rtol=1e-6)
    raw_neg = torch.full((1, M), -3.0)
    assert render_om(vis[:1], raw_neg, dt[:1], dt_ref).item() == 0.0  # ReLU: negative B is empty space


def test_clipped_om_is_om_up_to_one_and_still_lowers_a_background_pixel_above_one():
    M, dt_ref = 8, 0.01
    dt = torch.full((3,), dt_ref)
    vis = torch.ones(3, M)
    raw = torch.tensor([[0.05] * M, [1.0] * M, [3.0] * M], requires_grad=True)
    om, clipped = render_om(vis, raw, dt, dt_ref), render_om_clip(vis, raw, dt, dt_ref)
    assert om[0] < 1 < om[1] < om[2]
    torch.testing.assert_close(clipped, om.clamp(max=1.0))
    # target one: no gradient where the pixel already reaches it; target zero: pushed down everywhere
    (g_one,) = torch.autograd.grad(((clipped - 1) ** 2).sum(), raw, retain_graph=True)
    (g_zero,) = torch.autograd.grad((clipped**2).sum(), raw)
    assert torch.all(g_one[0] < 0) and torch.all(g_one[1:] == 0)
    assert torch.all(g_zero > 0)
    # the clip itself, above one: a gradient that lowers the pixel passes, one that raises it does not
    from ffksm_lite.selfmodel.render import _ClipFromAbove

    s = torch.tensor([0.5, 1.5, 2.0], requires_grad=True)
    (down,) = torch.autograd.grad(_ClipFromAbove.apply(s), s, torch.ones(3))
    (up,) = torch.autograd.grad(_ClipFromAbove.apply(s), s, -torch.ones(3))
    assert down.tolist() == [1.0, 1.0, 1.0] and up.tolist() == [-1.0, 0.0, 0.0]
    # what passes is OM's own gradient of the sum, scaled by the clipped pixel's error (one above one)
    (g_om,) = torch.autograd.grad((render_om(vis, raw, dt, dt_ref) ** 2).sum(), raw)
    torch.testing.assert_close(g_zero, g_om * (clipped / om).detach()[:, None])


def test_om_sum_does_not_depend_on_the_number_of_samples():
    """A slab of occupancy along a ray: the Riemann sum in dt_ref units is the same for 16 or 64 samples."""
    L, dt_ref = 0.72, 0.72 / 64
    for M in (16, 64, 256):
        t = (torch.arange(M) + 0.5) * (L / M)
        occ = ((t > 0.3) & (t < 0.36)).float()
        vis, raw = occ, torch.where(occ > 0, torch.tensor(50.0), torch.tensor(-1.0))
        pix = render_om(vis[None], raw[None], torch.tensor([L / M]), dt_ref).item()
        one_sample = (L / M) / dt_ref  # midpoint sums of a slab are exact up to one sample
        assert abs(pix - 0.06 / dt_ref) <= one_sample


def test_ray_grid_chords_through_the_ball():
    cam = look_at([1.0, 0.0, 0.1], [0.0, 0.0, 0.1], width=40, height=40, sampling="centre", fov_deg=60)
    g = RayGrid.from_camera(cam, [0.0, 0.0, 0.1], 0.3)
    centre = 20 * 40 + 20
    assert g.t_far[centre] - g.t_near[centre] == pytest.approx(0.6, abs=0.01)
    assert (~g.hits).any() and torch.all(g.t_far[~g.hits] == g.t_near[~g.hits])
    X, dt = sample_along(g, torch.tensor([[centre]]), 8)
    dist = (X[0, 0] - torch.tensor([0.0, 0.0, 0.1])).norm(dim=-1)
    assert torch.all(dist <= 0.3 + 1e-6)
    X2, _ = sample_along(g, torch.tensor([[centre]]), 8, torch.rand((1, 1, 8), generator=torch.Generator().manual_seed(0)))
    assert torch.all((X2[0, 0] - torch.tensor([0.0, 0.0, 0.1])).norm(dim=-1) <= 0.3 + 1e-6)


def test_rendering_is_differentiable_in_the_joint_angles(small_dataset):
    """Autograd of a rendered pixel with respect to the angles matches central finite differences."""
    torch.manual_seed(1)
    model = FFKSM(ModelConfig(init_density_bias=2.0, reach_m=0.36)).double()  # ReLU(B) alive at the sampled points
    sm = SelfModel(model, ViewGeometry.from_dataset(small_dataset))
    sm.grid.directions = sm.grid.directions.double()
    sm.grid.t_near, sm.grid.t_far, sm.grid.origin = sm.grid.t_near.double(), sm.grid.t_far.double(), sm.grid.origin.double()
    sm.J, sm.yaw_axis, sm.pitch_axis = sm.J.double(), sm.yaw_axis.double(), sm.pitch_axis.double()
    pix = torch.tensor([[4950, 3050, 2060]])
    a = torch.tensor([[0.3, -0.4, 0.5, 0.2]], dtype=torch.float64, requires_grad=True)
    f = lambda x: sm.render_rays(x, pix, 16).sum()  # noqa: E731
    f(a).backward()
    eps = 1e-6
    fd = []
    for j in range(4):
        d = torch.zeros_like(a)
        d[0, j] = eps
        fd.append((f(a.detach() + d) - f(a.detach() - d)).item() / (2 * eps))
    np.testing.assert_allclose(a.grad[0].numpy(), fd, rtol=1e-4, atol=1e-8)
    assert np.abs(fd).max() > 1e-4  # the check is not vacuous


def test_training_runs_checkpoints_and_resumes_to_the_same_weights(tmp_path, small_dataset):
    from ffksm_lite.selfmodel.checkpoint import load_checkpoint
    from ffksm_lite.selfmodel.train import train
    from ffksm_lite.selfmodel.train_config import TrainConfig

    cfg = TrainConfig(
        steps=12,
        images_per_batch=4,
        rays_per_image=16,
        samples_per_ray=8,
        eval_every=6,
        eval_images=2,
        checkpoint_every=4,
        crop_steps=3,
        restart_check_step=0,
        warmup_steps=2,
        bf16="off",
    )
    full = train(small_dataset, tmp_path / "full", cfg, progress=False)

    class Crash(Exception):
        pass

    def crash(step, loss):
        assert np.isfinite(loss)
        if step == 10:
            raise Crash

    with pytest.raises(Crash):
        train(small_dataset, tmp_path / "resumed", cfg, progress=False, callback=crash)
    resumed = train(small_dataset, tmp_path / "resumed", cfg, progress=False)  # continues from step 8
    for a, b in zip(full.model.state_dict().values(), resumed.model.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)
    loaded = load_checkpoint(tmp_path / "full")
    torch.testing.assert_close(loaded.model.head_in.weight, full.model.head_in.weight)
    import json

    metrics = json.loads((tmp_path / "full" / "metrics.json").read_text())
    assert [h["step"] for h in metrics["history"]] == [6, 12] and metrics["size_bytes"] <= 333_000
    with pytest.raises(ValueError, match="another configuration"):
        train(small_dataset, tmp_path / "full", TrainConfig(steps=13), progress=False)


def test_coarse_to_fine_rendering_equals_rendering_every_pixel(small_dataset):
    """With a compact body (an analytic ball in X'), the fast path renders the same image."""
    sm = SelfModel(FFKSM(ModelConfig().for_robot(small_dataset.robot)), ViewGeometry.from_dataset(small_dataset))
    centre = torch.tensor([0.03, -0.02, 0.15])

    def ball_points(X_virtual, image_bias):
        inside = ((X_virtual - centre).norm(dim=-1) < 0.04).float()
        return inside, torch.where(inside > 0, torch.tensor(5.0), torch.tensor(-1.0))

    sm.model.points = ball_points
    angles = np.array([[10.0, 20.0, 0.0, 0.0], [-40.0, 60.0, 0.0, 0.0]])
    with torch.no_grad():
        plain = sm.render_images(angles, fast=False)
        fast = sm.render_images(angles, fast=True)
    assert plain.sum() > 20  # the ball is in view
    torch.testing.assert_close(fast, plain)


def test_rendering_in_chunks_gives_the_pixels_of_one_pass(small_dataset):
    """The points per network call are speed, not results: silhouettes rendered a few thousand
    points at a time equal those of one pass over every point, coarse to fine and in full."""
    torch.manual_seed(3)
    sm = SelfModel(
        FFKSM(ModelConfig(init_density_bias=1.0).for_robot(small_dataset.robot)), ViewGeometry.from_dataset(small_dataset)
    )
    angles = np.array([[10.0, 20.0, -30.0, 40.0], [-40.0, 60.0, 50.0, -20.0]])
    for fast in (True, False):
        one_pass = sm.render_images(angles, n_samples=16, fast=fast, chunk_points=10**9)
        chunked = sm.render_images(angles, n_samples=16, fast=fast, chunk_points=3000)
        assert one_pass.max() > 0.1  # something is rendered
        torch.testing.assert_close(chunked, one_pass)
    assert not sm.render_images(angles).requires_grad  # inference: no graph kept


def testedge_band_is_the_dilation_minus_the_erosion(rng):
    from scipy import ndimage

    from ffksm_lite.selfmodel.sampling import edge_band

    masks = np.zeros((3, 30, 40), bool)
    masks[0, 5:20, 8:30] = True
    masks[1] = rng.random((30, 40)) > 0.7
    masks[2, 0:10, 0:3] = True  # touching the border
    for r in (1, 2):
        square = np.ones((2 * r + 1, 2 * r + 1), bool)
        for m, got in zip(masks, edge_band(masks, r), strict=True):
            want = ndimage.binary_dilation(m, square) & ~ndimage.binary_erosion(m, square, border_value=1)
            np.testing.assert_array_equal(got, want)


def test_edge_rays_start_near_the_silhouettes_edge_and_the_rest_are_drawn_as_before():
    from ffksm_lite.selfmodel.sampling import RaySampler, edge_band

    masks = np.zeros((5, 20, 20), bool)
    for i in range(5):
        masks[i, 4 + i : 12 + i, 5:15] = True
    hits = np.ones(400, bool)
    plain = RaySampler(masks, hits, 20, 20, 0.5)
    edged = RaySampler(masks, hits, 20, 20, 0.5, edge_px=1)
    images = np.array([0, 3, 4, 3])
    band = edge_band(masks, 1).reshape(5, -1)
    pix = edged.draw(images, 40, 0.1, False, np.random.default_rng(0), edge_fraction=0.5)
    assert all(band[img, pix[k, 4:24]].all() for k, img in enumerate(images))
    assert all(masks.reshape(5, -1)[img, pix[k, :4]].all() for k, img in enumerate(images))
    # without edge rays both samplers draw the very same rays from the same generator state
    a = plain.draw(images, 40, 0.1, False, np.random.default_rng(1))
    b = edged.draw(images, 40, 0.1, False, np.random.default_rng(1), edge_fraction=0.0)
    np.testing.assert_array_equal(a, b)


def test_the_ray_sampler_draws_what_it_drew_before_edge_rays_existed():
    """Golden rays from the sampler of commit 22bf178 (before edge rays): a run of the paper's recipe
    (--edge-fraction 0) still trains on the same batches."""
    from ffksm_lite.selfmodel.sampling import RaySampler

    masks = np.zeros((5, 20, 20), bool)
    for i in range(5):
        masks[i, 4 + i : 12 + i, 5:15] = True
    hits = np.ones(400, bool)
    hits[:40] = False
    sampler = RaySampler(masks, hits, 20, 20, 0.5)
    images = np.array([0, 3, 4, 3])
    whole = sampler.draw(images, 12, 0.25, False, np.random.default_rng(1))
    crop = sampler.draw(images, 12, 0.25, True, np.random.default_rng(2))
    assert whole.tolist() == [
        [231, 192, 168, 382, 52, 91, 336, 381, 129, 152, 352, 192],
        [187, 167, 292, 187, 271, 237, 70, 49, 351, 311, 341, 233],
        [246, 174, 254, 323, 84, 149, 84, 203, 391, 88, 177, 185],
        [267, 234, 288, 134, 47, 310, 62, 140, 219, 214, 82, 393],
    ]
    assert crop.tolist() == [
        [147, 229, 167, 154, 186, 266, 190, 114, 168, 225, 266, 247],
        [250, 153, 153, 110, 210, 152, 145, 230, 165, 211, 151, 130],
        [189, 286, 252, 231, 289, 187, 146, 228, 288, 291, 271, 233],
        [272, 246, 207, 133, 168, 169, 212, 206, 234, 274, 272, 252],
    ]


def test_a_run_from_before_edge_rays_existed_resumes_as_it_was_trained():
    from ffksm_lite.selfmodel.train_config import TrainConfig, config_differences

    old = {"train_config": {k: v for k, v in TrainConfig(edge_fraction=0.0).to_dict().items() if not k.startswith("edge")}}
    assert config_differences(old, {"train_config": TrainConfig(edge_fraction=0.0).to_dict()}) == []
    assert config_differences(old, {"train_config": TrainConfig(edge_fraction=0.25).to_dict()}) == [
        "train_config.edge_fraction: 0.0 there, 0.25 asked"
    ]

"""Camera sources (image folder, video file through OpenCV, the emulated rig) and the rig's frame transform."""

import numpy as np
import pytest

from ffksm_lite.rig.cameras import CameraError, EmulatorCamera, FrameTransform, ImageFolderCamera, OpenCVCamera, open_camera


def _frames(n=4, h=48, w=64):
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    return [np.roll(base, 3 * k, axis=1) for k in range(n)]


def test_transform_crops_rotates_and_resizes_in_that_order():
    img = np.zeros((40, 60, 3), np.uint8)
    img[5, 10] = 255  # inside the crop at (x=10, y=5) -> crop pixel (0, 0)
    t = FrameTransform(crop=(10, 5, 30, 20), rotate_deg=90)
    out = t.apply(img)
    assert out.shape == (30, 20, 3)
    assert out[29, 0].tolist() == [255, 255, 255]  # counter-clockwise: top-left goes to bottom-left
    assert FrameTransform(size=(16, 12)).apply(img).shape == (12, 16, 3)
    assert FrameTransform.from_dict(t.to_dict()) == t
    with pytest.raises(ValueError, match="does not fit a 60x40 frame"):
        FrameTransform(crop=(50, 0, 20, 10)).apply(img)
    with pytest.raises(ValueError, match="multiple of 90"):
        FrameTransform(rotate_deg=45)


def test_image_folder_in_name_order_then_a_clear_end(tmp_path):
    from PIL import Image

    frames = _frames(3)
    for k, f in enumerate(frames):
        Image.fromarray(f).save(tmp_path / f"frame_{k:03d}.png")
    cam = open_camera(str(tmp_path))
    assert isinstance(cam, ImageFolderCamera)
    for f in frames:
        np.testing.assert_array_equal(cam.read(), f)
    with pytest.raises(CameraError, match="no more images after 3"):
        cam.read()
    (tmp_path / "frame_000.png").write_bytes(b"not a png")
    with pytest.raises(CameraError, match="frame_000.png: not a readable image"):
        ImageFolderCamera(tmp_path).read()


def test_video_file_frames_come_back_as_rgb_and_the_end_is_an_error(tmp_path):
    import cv2

    yy, xx = np.mgrid[0:48, 0:64]
    frames = []
    for k in range(5):  # smooth images that JPEG keeps: gradients and a red square that moves
        f = np.stack([xx * 3, yy * 4, np.full_like(xx, 60)], -1).astype(np.uint8)
        f[10:26, 8 + 8 * k : 24 + 8 * k] = (255, 0, 0)
        frames.append(f)
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    writer.release()
    cam = open_camera(str(path))
    assert isinstance(cam, OpenCVCamera)
    got = [cam.read() for _ in frames]
    for g, f in zip(got, frames, strict=True):
        assert g.shape == f.shape and np.abs(g.astype(int) - f).mean() < 8  # MJPG is lossy
    k = 2
    assert got[k][18, 20 + 8 * k - 4, 0] > 200 and got[k][18, 20 + 8 * k - 4, 2] < 80  # red stays red: BGR -> RGB undone
    with pytest.raises(CameraError, match="no frame after 3 tries"):
        cam.read()
    cam.disconnect()
    with pytest.raises(CameraError, match="no such camera device"):
        open_camera(str(tmp_path / "missing.avi"))


def test_emulated_camera_renders_the_rig_and_a_dead_camera_is_an_error():
    from ffksm_lite.rig.arm import ServoArmBackend
    from ffksm_lite.rig.calibration import paper_calibration
    from ffksm_lite.robot.arms import load_robot

    with ServoArmBackend("emulated://arm2", paper_calibration(load_robot("arm2").joint_names)) as arm:
        frame = EmulatorCamera(arm, transform=FrameTransform(size=(50, 50))).read()
        assert frame.shape == (50, 50, 3) and frame.dtype == np.uint8 and frame.std() > 0
        with pytest.raises(CameraError, match="no frame after 3 tries"):
            EmulatorCamera(arm, fail=1.0).read()

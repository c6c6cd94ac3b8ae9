# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 9. The real robot: bus servos, a camera, and the same code path without hardware
#
# *Paper: Methods "Robot Hardware" and "Data Collection and Input Preparation"; the authors' robot code.*
#
# The paper's arms are four LewanSoul/Hiwonder LX bus servos on one half-duplex serial line,
# driven from a Jetson Nano, watched by a RealSense camera used as a plain RGB camera. Everything
# in chapters 1 to 8 ran in pybullet; this chapter runs the *rig* code path, the subpackage
# `ffksm_lite.rig`: the servo protocol (`rig.protocol`), the driver over pyserial (`rig.bus`), the
# calibration (`rig.calibration`), the arm behind the same backend interface the simulator
# implements (`rig.arm`), the cameras (`rig.cameras`), the feedback babbling of chapter 1 unchanged
# (`rig.collect.collect_on_rig`), and the video path (`rig.video`): film the arm while it babbles,
# log its joints, and turn both into a dataset.
#
# Without hardware (the default, `port = None`) the bus is the book's emulator
# (`emulated://arm2?...`), reached through pyserial exactly like `/dev/ttyUSB0`: it answers the
# real protocol bytes, its servos move at a finite speed and stall when the simulated arm
# collides, its horns are mounted a few ticks off centre with three joints flipped (so the rig
# must be calibrated), and its camera sees a room with clutter, a slow lighting drift and sensor
# noise. Give `port` (and your `calibration_file`, `camera`, `camera_model_file`) to run the same
# cells on a real rig; the cells that compare with the simulator's truth are skipped there.

# %% tags=["parameters"]
profile = "book"
run_dir = "../runs/book"
port = None  # e.g. "/dev/ttyUSB0"; None: the emulator
calibration_file = None  # a real rig's file from `python -m ffksm_lite servo calibrate`
camera = "emulated"  # a real rig: a device index ("0") or path
camera_model_file = None  # a real rig: intrinsics and T_world_cam of its frames (JSON)

# %%
import json
import logging
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ffksm_lite.book.chapter import save_metrics
from ffksm_lite.book.claims import ClaimChecks
from ffksm_lite.book.profiles import get_profile
from ffksm_lite.collection.babble import UniformSchedule
from ffksm_lite.collection.config import CollectConfig
from ffksm_lite.collection.segment import mask_iou
from ffksm_lite.rig.bus import LXBus
from ffksm_lite.rig.calibration import calibrate_at_zero, load_calibration
from ffksm_lite.rig.collect import RigSetup, collect_on_rig, load_camera_model, open_rig, simulator_truth
from ffksm_lite.rig.protocol import Command, PacketReader, encode, pack_u16
from ffksm_lite.rig.video import IngestConfig, ingest_video, record_session
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.selfmodel.evaluate import evaluate_model
from ffksm_lite.selfmodel.train import train
from ffksm_lite.selfmodel.train_config import TrainConfig
from ffksm_lite.viz.plots import show_images

logging.getLogger("ffksm_lite").setLevel(logging.WARNING)
P = get_profile(profile)
run = Path(run_dir)
work = run / "rig"
work.mkdir(parents=True, exist_ok=True)
emulated = port is None
bus_url = "emulated://arm2?speed=8&clutter=1&lighting=0.05&noise=3" if emulated else port
robot = load_robot("arm2")
print("bus:", bus_url, "(the emulated rig runs 8x faster than the wall clock)" if emulated else "")

# %% [markdown]
# ## The protocol, byte by byte
#
# A packet is `0x55 0x55`, the servo id (254 = all), the length (3 + parameter bytes), the
# command, the parameters (16-bit values little-endian) and a checksum: the bitwise NOT of the low
# byte of the sum of id, length, command and parameters (`ffksm_lite.rig.protocol.encode`,
# `ffksm_lite.rig.protocol.checksum`). With $n_p$ parameter bytes $p_1, \dots, p_{n_p}$:
#
# $$\mathrm{length} = 3 + n_p, \qquad
# \mathrm{checksum} = 255 - \left( (\mathrm{id} + \mathrm{length} + \mathrm{command} + \sum_{i=1}^{n_p} p_i) \bmod 256 \right).$$
#
# Positions are 0..1000 ticks over 240 degrees. The paper describes its servos (serial bus servos
# of 25 kg cm torque under position control) but not their protocol; this is the servo maker's
# (LewanSoul, "Bus Servo Communication Protocol"). The manual's example, "servo 1 to 500 ticks in
# 1000 ms", has id 1, length 7, command 1 and parameters `F4 01 E8 03` (500 and 1000, low byte
# first): the sum is 489, $489 \bmod 256 = 233$, and the checksum is $255 - 233 = 22$ = `0x16`:

# %%
move = encode(1, Command.MOVE_TIME_WRITE, pack_u16(500) + pack_u16(1000))
print(" ".join(f"{b:02X}" for b in move))
claims = ClaimChecks("09_real_robot", profile)  # every figure this chapter claims, checked against the registry's bars
claims.check("protocol_example_bytes", move == bytes.fromhex("55 55 01 07 01 F4 01 E8 03 16"))

# %% [markdown]
# ## The rig: which servos answer, and their calibration
#
# `servo scan` asks every id for its id; `servo calibrate` records, with the arm posed at its zero
# by hand (torque off), each servo's position as its centre $c_k$
# (`ffksm_lite.rig.calibration.calibrate_at_zero`). With the sign $s_k = \pm 1$ of each joint (by
# default $+1, -1, -1, -1$: three servos mounted flipped, as on the paper's arm) and the scale of
# the servo's datasheet, 1000 ticks over 240 degrees, a reading of $P_k$ ticks is the angle
# (`JointCalibration.to_deg`), and an angle is sent as the ticks (`JointCalibration.to_ticks`)
#
# $$A_k = s_k \, \frac{P_k - c_k}{\kappa}, \qquad P_k = \mathrm{round}(c_k + s_k \, \kappa \, A_k),
# \qquad \kappa = \frac{1000}{240} \approx 4.17 \text{ ticks per degree}.$$
#
# A command outside the joint's limits (here $\pm 90^\circ$) is refused before a byte is sent, and
# a calibration whose limits would lie outside the servo's 0..1000 ticks is refused when it is made.
# (The paper maps 500 +- 380 ticks to +-90 degrees, $\kappa' = 380/90 \approx 4.22$ ticks per
# degree, 1.3% more: on a servo that follows its datasheet, $380/\kappa = 91.2^\circ$, so that
# mapping is 1.2 degrees off at the limits, more than the 0.5 degree capture tolerance, and the
# babbling would count most commands near the limits as collisions; measured on the emulator.
# README, "Servo scale"; `ffksm_lite.rig.calibration.paper_calibration` keeps the paper's mapping.)

# %%
with LXBus(bus_url) as bus:
    ids = bus.scan(range(0, 8))
    print("servos answering:", ids)
    if calibration_file is None:
        if not emulated:
            raise ValueError(
                "a real rig needs its calibration_file (`servo calibrate` writes one with the arm posed at zero by hand)"
            )
        calibration = calibrate_at_zero(bus, robot.joint_names)  # the emulated arm powers up at its zero pose
        calibration.save(work / "rig_calibration.json")
    else:
        calibration = load_calibration(calibration_file)
    for j in calibration.joints:
        print(
            f"  {j.joint}: servo {j.servo_id}, zero at {j.center_ticks:.0f} ticks, sign {j.sign:+d}, "
            f"limits [{j.min_deg:g}, {j.max_deg:g}] deg, {bus.read_voltage_v(j.servo_id):.2f} V, {bus.read_temperature_c(j.servo_id)} C"
        )
    if emulated:
        packets = bus.port.emulator.log[-4:]
for direction, data in packets if emulated else []:
    for p in PacketReader().feed(data):
        print(
            f"{'host -> bus' if direction == 'rx' else 'bus -> host'}: {' '.join(f'{b:02X}' for b in data)}  "
            f"= servo {p.servo_id}, {Command(p.command).name}, params {p.params.hex(' ') or '-'}"
        )

# %% [markdown]
# ## Babbling on the rig
#
# The loop of chapter 1, unchanged (`ffksm_lite.rig.collect.collect_on_rig` runs
# `ffksm_lite.collection.collect.collect` on the rig): command a point of the 9 degree grid, read the joints
# until every one is within 0.5 degree (capture the frame) or the timeout has passed (a collision:
# drop the command, go back), chapter 1's rule
#
# $$\max_{k \in \{0,1,2,3\}} |\hat{A}_k(t_n) - A^{*}_k| \le 0.5^\circ,$$
#
# tested at every reading: the first reading that meets it captures the frame, unless a reading at
# $t_n \ge t_{\mathrm{out}}$ has already failed it (a collision). In the simulator a joint moves at
# once and $t_{\mathrm{out}}$ is the paper's 1 s; a servo needs time to get there (the ramp below),
# so on a rig the 1 s starts after the longest ramp the babbling limits allow
# (`ffksm_lite.rig.collect.rig_feedback_timeout_s`, my decision where the paper says only 1 s):
#
# $$t_{\mathrm{out}} = 1\,\mathrm{s} + \frac{\max_k (A_k^{\max} - A_k^{\min})}{180^\circ/\mathrm{s}} = 2\,\mathrm{s} \quad \text{for} \pm 90^\circ.$$
#
# On the bus (`ffksm_lite.rig.arm.ServoArmBackend`), a command $A^{*}$ becomes one `MOVE_TIME_WRITE`
# per servo with the ticks $P_k$ above and the move time
#
# $$T = \min\left(30000,\;
# \mathrm{round}\left(1000 \cdot \frac{\max_k |A^{*}_k - A^{\mathrm{prev}}_k|}{180}\right)\right)\,\mathrm{ms},$$
#
# $A^{\mathrm{prev}}$ the previous command (at connection, the pose read) and 180 degrees per second
# the default `ServoArmConfig.speed_deg_s`; the servo ramps its set point over $T$. A reading
# $\hat{A}_k(t_n)$ is one `POS_READ` per servo converted by `to_deg`, with 1/120 s between readings,
# and $t_n$ is the rig's clock (`ServoArmBackend.now_s`: on a real port, `time.monotonic`). A 180 degree move ramps for the whole of 1 s, so a
# timeout of 1 s from the command would drop every long free move as a collision on a real bus
# (`tests/test_rig.py` shows it on the emulator at real-time speed); hence $t_{\mathrm{out}}$ above.
# The emulated rig here runs 8 times faster than the wall clock (`speed=8`). The host reads the
# emulator's clock instead of the wall clock (`ServoArmBackend.now_s`), so $T$, the poll interval
# and $t_{\mathrm{out}}$ are the emulated rig's seconds, as they would be a real rig's, and only
# the wall-clock time shrinks (an eighth).
#
# Each sample is appended to the record log as it comes and fsync'ed, so a pulled cable or a crash
# loses at most the sample in flight; a servo that stops answering stops the run with one error
# naming it, the torque is released and the port closed, and running the same cell again resumes.

# %%
setup = RigSetup(bus_url, calibration, camera, load_camera_model(camera_model_file) if camera_model_file else None)
t0 = time.perf_counter()
rig_ds = collect_on_rig(setup, robot, work / f"rig_n{P.rig.samples}", CollectConfig(n_samples=P.rig.samples, seed=11))
collect_s = time.perf_counter() - t0
c = rig_ds.manifest["collection"]
print(
    f"{len(rig_ds)} samples, {c['n_collisions']} of {c['n_commands']} commands dropped as collisions, "
    f"{collect_s:.0f} s ({len(rig_ds) / collect_s:.1f} samples/s on this bus)"
)

# %%
idx = np.arange(6)
show_images(
    list(rig_ds.rgb[idx]) + list(rig_ds.body_mask[idx]),
    ncols=6,
    suptitle="frames from the rig's camera (clutter, lighting drift, noise) and their segmentation",
)
metrics = {
    "profile": profile,
    "emulated": emulated,
    "rig_samples": len(rig_ds),
    "rig_collisions": c["n_collisions"],
    "rig_commands": c["n_commands"],
    "collect_samples_per_s": len(rig_ds) / collect_s,
}
if emulated:
    true_body, true_ee = simulator_truth(robot, rig_ds.angles_deg)
    metrics["rig_segmentation_iou"] = {
        "body": float(mask_iou(rig_ds.body_mask, true_body).mean()),
        "ee": float(mask_iou(rig_ds.ee_mask, true_ee).mean()),
    }
    print(
        "segmentation against the simulator's truth: body IoU {body:.3f}, end effector {ee:.3f}".format(
            **metrics["rig_segmentation_iou"]
        )
    )

# %% [markdown]
# **Figure 9.1.** The first six babbling samples of the rig: top row, the frames from the rig's
# camera (on the emulator, with clutter behind the arm, a slow lighting drift and sensor noise);
# bottom row, the body masks that chapter 2's segmentation made of them, in matplotlib's default
# colour map (yellow robot, dark purple background). The clutter and the noise should be gone from
# the masks while the arm's silhouette stays whole.

# %% [markdown]
# ## Brief raw video: film the babbling, then ingest
#
# The other way in: the arm babbles while a camera films it continuously and the joints are
# logged with timestamps (here recorded from the emulated camera by
# `ffksm_lite.rig.video.record_session`: a lossless video, `frames.csv` with each frame's time,
# `joints.csv` with the joint reading taken with each frame). Ingestion
# (`ffksm_lite.rig.video.ingest_video`) aligns every frame with the joint log, drops frames taken
# while the arm moved and frames with no reading near them, keeps one frame per still pose, and takes
# the median background and segments as in chapter 2 (its robust median, the default). The filmed
# commands are drawn off the babbling grid (uniformly in the joint ranges), so that the film's poses,
# on which the self-model is scored below, can never repeat one of the babbling run's.
#
# The alignment (`ffksm_lite.rig.video.still_frames`) has no equation in the paper; it applies the
# paper's 0.5 degree capture tolerance to a film. Frame $i$ has the time $t_i$ on the joint log's
# clock (from `frames.csv`, or $t_{\mathrm{start}} + i/\mathrm{fps}$ without one); the log holds readings
# $\hat{A}(\tau_m)$ at times $\tau_1 < \dots < \tau_N$, and $\bar{A}(t)$ is the log linearly
# interpolated between them (`JointLog.at`). With $w$ the median interval between frames, frame $i$
# is kept as still when
#
# $$\min_m |t_i - \tau_m| \le 0.1\,\mathrm{s}, \qquad \tau_1 \le t_i \le \tau_N,
# \qquad \mu_i = \max_k \left( \max_{a \in Q_i} a_k - \min_{a \in Q_i} a_k \right) \le 0.5^\circ,$$
#
# where $Q_i$ holds the readings with $|\tau_m - t_i| \le w$ and the two interpolated poses
# $\bar{A}(t_i - w)$ and $\bar{A}(t_i + w)$: no joint moved more than 0.5 degree within one frame
# period either side of the frame. Consecutive still frames belong to one pose while every joint
# stays within 0.5 degree of the pose's first frame; of each pose the middle frame is kept, with the
# angles $\bar{A}(t_i)$ (README, "Video ingestion"). Here the log has a reading at every frame's
# time, so the alignment is exact; a rig whose camera and logger run on their own clocks relies on
# the 0.1 s gap and the interpolation.

# %%
schedule = UniformSchedule(robot.limits_deg, seed=12)
commands = [schedule.command(k) for k in range(P.rig.video_commands)]
video_dir = work / f"video_c{P.rig.video_commands}"
with open_rig(setup) as arm:
    camera_model = setup.camera_model or arm.camera.emulator().sim.camera
    if not (video_dir / "video.avi").exists():
        record_session(arm, commands, video_dir, fps=15)
video_ds = ingest_video(
    video_dir / "video.avi",
    video_dir / "joints.csv",
    camera_model,
    robot,
    work / f"video_ds_c{P.rig.video_commands}",
    IngestConfig(seed=12),
    frame_times=video_dir / "frames.csv",
)
st = video_ds.manifest["collection"]["ingest_stats"]
print(
    f"{st['frames']} frames: {st['moving']} while moving, {st['unaligned']} unaligned, {st['still']} still in "
    f"{st['still_periods']} poses -> {len(video_ds)} samples"
)
metrics["video"] = st

# %%
import csv

rows = list(csv.reader(open(video_dir / "joints.csv")))[1:]
t = np.array([float(r[0]) for r in rows])
q = np.array([[float(x) for x in r[1:]] for r in rows])
fig, ax = plt.subplots(figsize=(9, 2.8))
for j in range(4):
    ax.plot(t, q[:, j], lw=1, label=f"A{j}")
frame_t = np.array([float(r[1]) for r in list(csv.reader(open(video_dir / "frames.csv")))[1:]])
ax.plot(frame_t[video_ds.command_index], video_ds.angles_deg[:, 1], "k|", ms=12, label="kept frames (A1)")
ax.set(xlabel="time (s)", ylabel="joint angle (deg)", xlim=(0, min(t[-1], 20)), title="joint log and the frames kept")
ax.legend(fontsize=7, ncol=5)
fig.tight_layout()
if emulated:
    vb, _ = simulator_truth(robot, video_ds.angles_deg)
    metrics["video_segmentation_iou"] = float(mask_iou(video_ds.body_mask, vb).mean())
    print(f"video frames' segmentation against the simulator's truth: body IoU {metrics['video_segmentation_iou']:.3f}")

# %% [markdown]
# **Figure 9.2.** The filmed session's joint log: the four joint angles A0 to A3 (degrees) against
# time (seconds, the first 20 s at most), with a black tick at the time and A1 angle of every frame
# that ingestion kept. The ticks should sit on the flat stretches where the arm holds a pose, one
# tick per pose, and none on the ramps between poses.

# %% [markdown]
# ## The rig's dataset feeds the self-model
#
# A self-model trained on the babbling samples of the rig (chapter 3's training, shorter), scored
# on the poses of the video, which it never saw: per-pixel MSE against their segmented
# silhouettes, with the baselines drawn from the rig's training images; on the emulator also
# against the simulator's exact silhouettes.

# %%
t0 = time.perf_counter()
# A short run checks for the all-black collapse (the paper's restart trick) at step 100 rather than
# halfway: a collapsed model is flat black by then, while one that learns is already well below the
# black image's MSE at step 75 (measured on this chapter's ci run, where two of three starts collapsed,
# with the paper's OM and no edge rays; the book's recipe is not re-measured here).
rig_cfg = TrainConfig(
    steps=P.rig.train_steps, eval_every=max(P.rig.train_steps // 4, 50), eval_images=P.training.val_images, restart_check_step=100
)
sm = train(rig_ds, work / f"train_rig_s{P.rig.train_steps}", rig_cfg)
train_s = time.perf_counter() - t0
ev = evaluate_model(sm, rig_ds, video_ds, split=None)
s = ev.summary()
restarts = json.loads((work / f"train_rig_s{P.rig.train_steps}" / "metrics.json").read_text())["restarts"]
print(
    f"trained {P.rig.train_steps} steps on {len(rig_ds.indices('train'))} rig images in {train_s / 60:.1f} min ({restarts} restarts)"
)
print(
    f"on the {len(video_ds)} video poses: OM {s['OM']['mean']:.4f}, NN {s['NN']['mean']:.4f}, RS {s['RS']['mean']:.4f}, "
    f"black {s['black']['mean']:.4f}; silhouette IoU {s['OM_iou']['mean']:.2f}"
)
metrics["self_model"] = {
    "steps": P.rig.train_steps,
    "restarts": restarts,
    "train_images": int(len(rig_ds.indices("train"))),
    "train_minutes": train_s / 60,
    **s,
}
if emulated:
    metrics["self_model"]["iou_vs_truth"] = float(mask_iou(ev.predictions > 0.5, vb).mean())
    print(f"rendered silhouettes against the simulator's truth: IoU {metrics['self_model']['iou_vs_truth']:.2f}")

# %%
k = np.arange(min(6, len(video_ds)))
show_images(
    list(video_ds.body_mask[k]) + list(ev.predictions[k]),
    ncols=6,
    suptitle="video poses: segmented silhouette (top), the rig-trained self-model's rendering (bottom)",
)

# %% [markdown]
# **Figure 9.3.** Six poses of the filmed session, none of which the self-model trained on: top row,
# the silhouette segmented from the video frame; bottom row, the image the rig-trained self-model
# renders for the same joint angles. Both use matplotlib's default colour map (yellow robot or a high
# predicted pixel value, dark purple background); the two rows should show the same arm in the same
# pose.

# %% [markdown]
# ## The claims
#
# The rig path works end to end: the feedback babbling filled the dataset, the video path turned a
# film into samples, and the self-model learned from the rig's frames what the arm looks like at
# poses it never saw (better than the nearest training image). On the emulator, the segmentation
# of the rig's frames agrees with the simulator's exact silhouettes (clutter, a lighting drift and
# sensor noise notwithstanding) and so do the self-model's renderings.

# %%
sm_s = metrics["self_model"]
scale = f"{profile}, {sm_s['train_images']} rig train images, {sm_s['steps']} steps, {sm_s['OM']['n']} video poses"
claims.check("rig_dataset_complete", len(rig_ds) == P.rig.samples and len(video_ds) >= 0.8 * P.rig.video_commands, scale=profile)
claims.check("test_overlap", sm_s["overlap"]["within_tol"], "video poses vs the rig's", scale)
claims.check("rig_om_over_nn", sm_s["OM_over_NN"], scale=scale)
if emulated:
    claims.check("rig_seg_body_iou", metrics["rig_segmentation_iou"]["body"], scale=f"{profile}, {len(rig_ds)} rig frames")
    claims.check("video_seg_iou", metrics["video_segmentation_iou"], scale=f"{profile}, {len(video_ds)} video frames")
    claims.check("rig_iou_vs_truth", sm_s["iou_vs_truth"], scale=scale)
save_metrics(run, "09_real_robot", metrics, claims)
print(claims.summary())
claims.assert_floors()

# %% [markdown]
# ## Exercises
#
# 1. **Predict, then check.** An LX packet ends with a checksum, the complement of the low byte of
#    the sum of its id, length, command and parameters. Compute by hand the checksum of "servo 1,
#    move to 500 ticks in 1000 ms" (`MOVE_TIME_WRITE`, parameters 500 and 1000 as little-endian
#    16-bit numbers), then run the cell below. Predict too what the packet reader does with the
#    same packet one bit flipped. *Hint:* 500 is 0x01F4 and 1000 is 0x03E8.
# 2. **Explain a failure.** The emulated rig's feedback rule waits longer than the simulator's
#    1 s before calling a command a collision. Why must a real servo's timeout depend on its speed
#    and the largest move of a command? *Hint:* `ffksm_lite.rig.collect.rig_feedback_timeout_s`.
# 3. **Change a parameter and predict.** Run the rig collection with clutter on the table
#    (`emulated://arm2?clutter=1`). Predict which of the segmentation's errors grows, and whether
#    the self-model trained on it still beats Nearest Neighbour. *Hint:* the median background
#    contains the clutter too.

# %%
packet = encode(1, Command.MOVE_TIME_WRITE, pack_u16(500) + pack_u16(1000))
print(f"packet {packet.hex(' ')}: checksum {packet[-1]:#04x}, by hand {(~(1 + 7 + 1 + 0xF4 + 0x01 + 0xE8 + 0x03)) & 0xFF:#04x}")
flipped = bytearray(packet)
flipped[5] ^= 0x01
reader = PacketReader()
print(f"one bit flipped: {len(reader.feed(bytes(flipped)))} packets read; the reader says {reader.errors}")

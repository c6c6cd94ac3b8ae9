"""The simulated world: the arm in pybullet (headless), its fixed camera, and ground truth.

:class:`SimBackend` implements :class:`ffksm_lite.robot.backend.RobotBackend`: position-controlled
joints with the servos' torque and speed limits, a ground plane, self-collision between
non-adjacent links, and a camera :attr:`SceneConfig.camera_distance_m` = 1 m in front of the
robot aimed at ``J`` (the intersection of the first two joint axes) with a 42 degree field of
view, rendered by TinyRenderer. Each capture also returns the exact silhouettes from pybullet's
segmentation mask and the end-effector position from forward kinematics.

Notebook ``01_data_collection`` walks through it.

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ffksm_lite.config import option
from ffksm_lite.robot.backend import Capture, GroundTruth, check_joint_command
from ffksm_lite.robot.camera import PinholeCamera, look_at
from ffksm_lite.robot.urdf import RobotDescriptionError, RobotModel

__all__ = ["SceneConfig", "SimBackend", "make_camera"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SceneConfig:
    """The world around the arm. Lengths in metres, angles in degrees, colours in [0, 1].

    The robot is painted black (blue end effector) on a white backdrop over a light grey floor,
    lit mostly from the camera's side, so that the paper's colour thresholds have real work to do
    (the floor and backdrop differ from the body by ~0.8, the blue from pure blue by < 0.4).
    """

    width: int = option(100, "image width in pixels")
    height: int = option(100, "image height in pixels")
    fov_deg: float = option(42.0, "vertical field of view of the camera")
    camera_distance_m: float = option(1.0, "camera distance from J")
    camera_azimuth_deg: float = option(0.0, "camera azimuth around J; 0: on the world +x axis, looking at J")
    ground_rgba: tuple[float, float, float, float] = option((0.82, 0.82, 0.8, 1.0), "colour of the floor")
    light_direction: tuple[float, float, float] = option((1.0, 0.3, 0.8), "direction towards the light")
    light_ambient: float = option(0.7, "ambient light")
    light_diffuse: float = option(0.35, "diffuse light")
    light_specular: float = option(0.02, "specular light")
    timestep_s: float = option(1.0 / 240.0, "physics time step")
    solver_iterations: int = option(50, "physics solver iterations per step")
    gravity_m_s2: float = option(9.81, "gravity")

    def __post_init__(self):
        if self.width < 8 or self.height < 8:
            raise ValueError(f"image size must be at least 8x8, got {self.width}x{self.height}")
        if not 1.0 <= self.fov_deg <= 150.0:
            raise ValueError(f"fov_deg must be in [1, 150], got {self.fov_deg}")
        if self.camera_distance_m <= 0.1:
            raise ValueError(f"camera_distance_m must exceed 0.1 m, got {self.camera_distance_m}")
        if not 0 < self.timestep_s <= 0.02:
            raise ValueError(f"timestep_s must be in (0, 0.02], got {self.timestep_s}")

    def to_dict(self) -> dict:
        return asdict(self)


def make_camera(robot: RobotModel, scene: SceneConfig) -> PinholeCamera:
    """The fixed camera of the scene, aimed at the robot's pivot J."""
    az = np.radians(scene.camera_azimuth_deg)
    eye = robot.J_world + scene.camera_distance_m * np.array([np.cos(az), np.sin(az), 0.0])
    return look_at(eye, robot.J_world, (0.0, 0.0, 1.0), scene.fov_deg, scene.width, scene.height, sampling="tiny_renderer")


@contextlib.contextmanager
def _quiet_c_output():
    """Silence what C code writes to file descriptors 1 and 2 (Python's own streams are untouched)."""
    saved = []
    try:
        for stream in (sys.__stdout__, sys.__stderr__):
            try:
                fd = stream.fileno()
            except (AttributeError, ValueError, OSError):
                continue
            stream.flush()
            saved.append((fd, os.dup(fd)))
        with open(os.devnull, "wb") as null:
            for fd, _ in saved:
                os.dup2(null.fileno(), fd)
        yield
    finally:
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)


class SimBackend:
    """A pybullet arm behind the :class:`~ffksm_lite.robot.backend.RobotBackend` interface.

    Use as a context manager (``with SimBackend(robot) as sim: ...``) or call ``connect`` and
    ``disconnect``. Each instance owns its own pybullet client, so several can coexist.
    """

    def __init__(self, robot: RobotModel, scene: SceneConfig | None = None):
        self.robot = robot
        self.scene = scene or SceneConfig()
        self.camera = make_camera(robot, self.scene)
        self.joint_names = robot.joint_names
        self.limits_deg = robot.limits_deg.copy()
        self._client = None
        self._time_s = 0.0
        self._tmpdir: tempfile.TemporaryDirectory | None = None

    # --- lifecycle -------------------------------------------------------------------------
    def connect(self) -> None:
        if self._client is not None:
            return
        with _quiet_c_output():  # pybullet prints its build time and argv[0] from C
            import pybullet
            from pybullet_utils import bullet_client

            self._pb = pybullet
            c = self._client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self._cid = c._client
        c.setTimeStep(self.scene.timestep_s)
        c.setPhysicsEngineParameter(numSolverIterations=self.scene.solver_iterations)
        c.setGravity(0, 0, -self.scene.gravity_m_s2)
        ground_col = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[2.0, 2.0, 0.01])
        ground_vis = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=[2.0, 2.0, 0.01], rgbaColor=list(self.scene.ground_rgba))
        self.ground_id = c.createMultiBody(0, ground_col, ground_vis, basePosition=[0, 0, -0.01])
        self.obstacle_ids: list[int] = []
        self.robot_id = self._load_robot(c)
        self._joint_index, self._link_index = self._index_joints(c)
        self._exclude_rigid_contacts(c)
        self._joint_ids = [self._joint_index[n] for n in self.joint_names]
        self._ee_link_index = self._link_index[self.robot.ee_link]
        self._moving_link_indices = [self._link_index[n] for n in self.robot.moving_links]
        self._max_force = [self._joint_spec(n).effort_nm for n in self.joint_names]
        self._max_vel = [self._joint_spec(n).velocity_rad_s for n in self.joint_names]
        self._view = self.camera.pybullet_view_matrix()
        self._proj = self.camera.pybullet_projection_matrix()
        self._time_s = 0.0
        self._target_deg = np.zeros(4)
        self.command_joints_deg(np.clip(np.zeros(4), self.limits_deg[:, 0], self.limits_deg[:, 1]))

    def disconnect(self) -> None:
        if self._client is not None:
            try:
                self._client.disconnect()
            finally:
                self._client = None
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None

    def __enter__(self) -> SimBackend:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()

    @property
    def client(self):
        if self._client is None:
            raise RuntimeError("SimBackend is not connected; call connect() or use it in a with-block")
        return self._client

    # --- the robot interface ---------------------------------------------------------------
    def command_joints_deg(self, q_deg) -> None:
        q = check_joint_command(q_deg, self.limits_deg, self.joint_names)
        self._target_deg = q.copy()
        c = self.client
        for k, name in enumerate(self.joint_names):
            c.setJointMotorControl2(
                self.robot_id,
                self._joint_index[name],
                self._pb.POSITION_CONTROL,
                targetPosition=float(np.radians(q[k])),
                force=self._max_force[k],
                maxVelocity=self._max_vel[k],
            )

    def release_joint(self, k: int) -> None:
        """Joint ``k`` goes limp (no motor torque) until the next command: a servo with its torque off."""
        c = self.client
        c.setJointMotorControl2(self.robot_id, self._joint_ids[k], self._pb.VELOCITY_CONTROL, targetVelocity=0.0, force=0.0)

    def read_joints_deg(self) -> np.ndarray:
        states = self._pb.getJointStates(self.robot_id, self._joint_ids, physicsClientId=self._cid)
        return np.degrees([s[0] for s in states])

    def now_s(self) -> float:
        return self._time_s

    def wait_s(self, dt_s: float) -> None:
        n = max(1, int(round(dt_s / self.scene.timestep_s)))
        step, cid = self._pb.stepSimulation, self._cid
        for _ in range(n):
            step(physicsClientId=cid)
        self._time_s += n * self.scene.timestep_s

    def capture(self) -> Capture:
        """Render the camera now; the frame comes with its exact masks and FK end effector."""
        q_deg = self.read_joints_deg()
        rgb, seg = self.render()
        obj = seg & ((1 << 24) - 1)
        link = (seg >> 24) - 1
        robot = (seg >= 0) & (obj == self.robot_id)
        body = robot & np.isin(link, self._moving_link_indices)
        ee = robot & (link == self._ee_link_index)
        gt = GroundTruth(body, ee, self.robot.ee_position_world(np.radians(q_deg)))
        return Capture(rgb, q_deg, self._time_s, gt)

    # --- simulator-only helpers ------------------------------------------------------------
    def link_labels(self) -> np.ndarray:
        """Which moving link the camera sees at each pixel now (H, W) int: the index into
        ``robot.moving_links``, -1 where it sees none (the front-most surface decides)."""
        _, seg = self.render()
        obj, link = seg & ((1 << 24) - 1), (seg >> 24) - 1
        labels = np.full(seg.shape, -1, dtype=np.int64)
        for k, index in enumerate(self._moving_link_indices):
            labels[(seg >= 0) & (obj == self.robot_id) & (link == index)] = k
        return labels

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """One TinyRenderer frame: rgb (H, W, 3) uint8 and the raw segmentation mask (H, W) int."""
        s = self.scene
        _, _, rgba, _, seg = self.client.getCameraImage(
            s.width,
            s.height,
            self._view,
            self._proj,
            renderer=self._pb.ER_TINY_RENDERER,
            shadow=0,
            lightDirection=list(s.light_direction),
            lightAmbientCoeff=s.light_ambient,
            lightDiffuseCoeff=s.light_diffuse,
            lightSpecularCoeff=s.light_specular,
            flags=self._pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(s.height, s.width, 4)[:, :, :3].copy()
        return rgb, np.asarray(seg, dtype=np.int64).reshape(s.height, s.width)

    def set_joints_deg(self, q_deg) -> None:
        """Teleport the joints (no motion, no collision check) and hold them there."""
        q = check_joint_command(q_deg, self.limits_deg, self.joint_names)
        for k, name in enumerate(self.joint_names):
            self.client.resetJointState(self.robot_id, self._joint_index[name], float(np.radians(q[k])))
        self.command_joints_deg(q)

    def add_box(self, center_m, size_m, rgba=(0.85, 0.35, 0.2, 1.0)) -> int:
        """A static box obstacle (a planning scene's); returns its pybullet body id."""
        c = self.client
        half = [float(v) / 2 for v in size_m]
        col = c.createCollisionShape(self._pb.GEOM_BOX, halfExtents=half)
        vis = c.createVisualShape(self._pb.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba))
        body = c.createMultiBody(0, col, vis, basePosition=[float(v) for v in center_m])
        self.obstacle_ids.append(body)
        return body

    def in_collision(self, margin_m: float = 0.0) -> bool:
        """Whether the robot touches the ground (other than its base), an obstacle or itself, at this instant.

        With ``margin_m`` > 0, also whether any link but the base is closer than that to the ground
        or to an obstacle (pybullet's closest points; self-contact is always tested at zero, since
        neighbouring links touch at their joints).
        """
        c = self.client
        c.performCollisionDetection()
        for pt in c.getContactPoints(bodyA=self.robot_id):
            other, link_a, dist = pt[2], pt[3], pt[8]
            if other == self.ground_id and link_a == -1:
                continue  # the base stands on the ground
            if dist <= 0.0:
                return True
        if margin_m > 0:
            for other in [self.ground_id, *self.obstacle_ids]:
                for pt in c.getClosestPoints(self.robot_id, other, margin_m):
                    if pt[3] != -1 or other != self.ground_id:
                        return True
        return False

    def self_contacts(self) -> list[tuple[str, str]]:
        """The pairs of the robot's links that touch each other now (their names), after the pairs
        that never move relative to each other are left out (:meth:`_exclude_rigid_contacts`)."""
        c = self.client
        c.performCollisionDetection()
        names = {i: n for n, i in self._link_index.items()}
        pairs = {
            tuple(sorted((names[pt[3]], names[pt[4]])))
            for pt in c.getContactPoints(bodyA=self.robot_id, bodyB=self.robot_id)
            if pt[8] <= 0.0
        }
        return sorted(pairs)

    def link_world_pose(self, link_name: str) -> np.ndarray:
        """pybullet's own world pose (4, 4) of a link's URDF frame (for tests against FK)."""
        from ffksm_lite.robot.transforms import make_T, quat_to_matrix

        idx = self._link_index[link_name]
        if idx == -1:  # pybullet reports the base's inertial frame; undo its local offset
            c = self.client
            com_pos, com_orn = c.getBasePositionAndOrientation(self.robot_id)
            local_pos, local_orn = c.getDynamicsInfo(self.robot_id, -1)[3:5]
            inv_pos, inv_orn = c.invertTransform(local_pos, local_orn)
            pos, orn = c.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
        else:
            st = self.client.getLinkState(self.robot_id, idx, computeForwardKinematics=True)
            pos, orn = st[4], st[5]
        return make_T(quat_to_matrix(orn), pos)

    # --- internals -------------------------------------------------------------------------
    def _joint_spec(self, name):
        return next(j for j in self.robot.joints if j.name == name)

    def _load_robot(self, c) -> int:
        src = Path(self.robot.source)
        if src.suffix == ".urdf" and src.is_file() and src.read_text(encoding="utf-8") == self.robot.urdf_text:
            path = src  # its relative mesh paths resolve beside it
        else:
            self._tmpdir = tempfile.TemporaryDirectory(prefix="ffksm_urdf_")
            path = Path(self._tmpdir.name) / f"{self.robot.name}.urdf"
            path.write_text(self.robot.urdf_text, encoding="utf-8")
        flags = self._pb.URDF_USE_SELF_COLLISION | self._pb.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        try:
            body = c.loadURDF(str(path), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True, flags=flags)
        except Exception as exc:  # pybullet raises a bare error without the reason
            raise RobotDescriptionError(self.robot.source, f"pybullet could not load this URDF ({exc})") from exc
        if (self.robot.description or {}).get("paint") == "paper":
            for link in range(-1, c.getNumJoints(body)):  # painted: a mesh's own texture would show through
                c.changeVisualShape(body, link, textureUniqueId=-1)
        return body

    def _exclude_rigid_contacts(self, c) -> None:
        """Links that cannot move relative to each other (one rigid group through fixed joints, a
        held gripper's among them) and links joined by a joint do not collide: published
        descriptions often ship overlapping collision boxes for a gripper's bar, fingers and prop,
        which would put the arm in collision at every pose."""
        group = {name: name for name in self._link_index}

        def top(n: str) -> str:
            while group[n] != n:
                n = group[n]
            return n

        for j in self.robot.joints:
            if j.kind == "fixed" and j.parent in group and j.child in group:
                group[top(j.child)] = top(j.parent)
        members: dict[str, list[str]] = {}
        for name in self._link_index:
            members.setdefault(top(name), []).append(name)
        pairs = {tuple(sorted((a, b))) for m in members.values() for a in m for b in m if a != b}
        pairs |= {tuple(sorted((j.parent, j.child))) for j in self.robot.joints if j.parent in group and j.child in group}
        for a, b in sorted(pairs):
            c.setCollisionFilterPair(self.robot_id, self.robot_id, self._link_index[a], self._link_index[b], enableCollision=0)

    def _index_joints(self, c):
        joint_index, link_index = {}, {self.robot.root_link: -1}
        for i in range(c.getNumJoints(self.robot_id)):
            info = c.getJointInfo(self.robot_id, i)
            joint_index[info[1].decode()] = i
            link_index[info[12].decode()] = i
            c.setJointMotorControl2(self.robot_id, i, self._pb.VELOCITY_CONTROL, force=0)
        missing = [n for n in self.joint_names if n not in joint_index]
        if missing:
            raise RobotDescriptionError(self.robot.source, f"pybullet does not see joints {missing}")
        return joint_index, link_index

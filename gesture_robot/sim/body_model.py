"""The robot's own body model (MJCF or URDF, `RobotDescription.model_path`), compiled once here.

Everything that simulates or reads the robot's kinematics (`SimWorld`, the retargeting's
`retarget.chain_solver`) gets its `mujoco.MjModel` from `compile_body_model`, so a robot is its
robot file plus its model file and no code. MuJoCo compiles URDF as well as MJCF; what a lab's
URDF lacks is filled in here, the same way for every robot:

- a position actuator for every joint of the robot file that has none, with the servo-like
  figures of MuJoCo Menagerie's Robotis OP3 (`DEFAULT_KP_NM_RAD`, `DEFAULT_FORCE_NM`), and
  joint damping / armature of that model where the file gives none (an undamped URDF joint
  under a stiff position servo would ring);
- the cameras render and the CLI name (`gesture_robot.sim.CAMERAS`: "front", "three_quarter"), placed from the
  model's own extent, where the file has none;
- for a URDF, contacts off (as in the shipped MJCFs: the torso is fixed and keeping the hands out
  of the body is the retargeting's job) and its `<collision>` shapes drawn (MuJoCo keeps those of
  a URDF; visuals only where the URDF's `<mujoco><compiler discardvisual="false"/></mujoco>` asks).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gesture_robot.sim.viewer import select_gl_backend

select_gl_backend()
import mujoco  # noqa: E402  (MUJOCO_GL must be set first)

from gesture_robot.description import RobotDescription  # noqa: E402
from gesture_robot.errors import ConfigError  # noqa: E402
from gesture_robot.sim import CAMERAS  # noqa: E402  (every model has them after compiling; placed here)

#: Position-servo figures for joints whose model has no actuator: MuJoCo Menagerie,
#: robotis_op3/op3.xml, default class (kp 21.1 N m/rad, forcerange +-5 N m, damping 1.084
#: N m s/rad, armature 0.045 kg m^2) -- a Dynamixel-driven humanoid's joints.
DEFAULT_KP_NM_RAD = 21.1
DEFAULT_FORCE_NM = 5.0
DEFAULT_DAMPING_NM_S_RAD = 1.084
DEFAULT_ARMATURE_KG_M2 = 0.045
#: Camera distance in model extents (stat.extent: the model's size), and the three-quarter view's
#: azimuth from the front (rad) and height above the centre in extents.
_CAMERA_DISTANCE_EXTENTS = 2.2
_THREE_QUARTER_AZIMUTH_RAD = math.radians(40.0)
_CAMERA_RISE_EXTENTS = 0.25


def _spec(path: Path) -> mujoco.MjSpec:
    if not path.is_file():
        raise ConfigError(path, None, "body model file not found", "give an existing MJCF (.xml) or URDF (.urdf)")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except ValueError as exc:
        raise ConfigError(path, None, f"MuJoCo cannot read it ({exc})", "fix the MJCF / URDF") from exc


def _compiled(spec: mujoco.MjSpec, path: Path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as exc:
        raise ConfigError(path, None, f"MuJoCo cannot compile it ({exc})", "fix the MJCF / URDF") from exc


def _add_missing_actuators(spec: mujoco.MjSpec, robot: RobotDescription, path: Path) -> None:
    joints = {joint.name: joint for joint in spec.joints}
    driven = {actuator.target for actuator in spec.actuators}
    for joint in robot.joints:
        body_joint = joints.get(joint.name)
        if body_joint is None:
            raise ConfigError(
                robot.path,
                f"joints.{joint.name}",
                f"joint not found in the body model {path}",
                "name the model's joints in the robot file, or the robot's model in `model = ...`",
            )
        if joint.name in driven:
            continue
        damping = np.atleast_1d(np.asarray(body_joint.damping, dtype=np.float64)).copy()
        if damping[0] == 0:  # MuJoCo 3.3+ holds damping as an array (linear term first)
            damping[0] = DEFAULT_DAMPING_NM_S_RAD
            body_joint.damping = damping if damping.size > 1 else float(damping[0])
        if body_joint.armature == 0:
            body_joint.armature = DEFAULT_ARMATURE_KG_M2
        actuator = spec.add_actuator(name=joint.name, target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=DEFAULT_KP_NM_RAD)
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-DEFAULT_FORCE_NM, DEFAULT_FORCE_NM]


def _camera_quat(forward: np.ndarray) -> np.ndarray:
    """Orientation of a camera looking along `forward` (world), its up as close to +z as it goes."""
    look = forward / np.linalg.norm(forward)
    right = np.cross(look, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, look)
    frame = np.stack([right, up, -look], axis=1)  # MuJoCo cameras look along their -z
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, frame.reshape(-1))
    return quat


def _add_missing_cameras(spec: mujoco.MjSpec, model: mujoco.MjModel) -> bool:
    have = {camera.name for camera in spec.cameras}
    if all(name in have for name in CAMERAS):
        return False
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    centre = data.subtree_com[0].copy()
    distance = _CAMERA_DISTANCE_EXTENTS * float(model.stat.extent)
    rise = _CAMERA_RISE_EXTENTS * float(model.stat.extent)
    views = {"front": 0.0, "three_quarter": _THREE_QUARTER_AZIMUTH_RAD}
    for name, azimuth in views.items():
        if name in have:
            continue
        offset = np.array([distance * math.cos(azimuth), distance * math.sin(azimuth), rise])
        spec.worldbody.add_camera(name=name, pos=centre + offset, quat=_camera_quat(-offset), fovy=42.0)
    return True


def compile_body_model(robot: RobotDescription, path: str | Path | None = None) -> mujoco.MjModel:
    """The robot's model (`robot.model_path`, or `path`) compiled, with actuators and cameras filled in."""
    model_path = Path(path) if path is not None else robot.model_path
    spec = _spec(model_path)
    if model_path.suffix.lower() == ".urdf":
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    _add_missing_actuators(spec, robot, model_path)
    model = _compiled(spec, model_path)
    if _add_missing_cameras(spec, model):
        model = _compiled(spec, model_path)
    return model

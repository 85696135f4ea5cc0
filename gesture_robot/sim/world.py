"""The MuJoCo robot (the robot file's own model, `robot.model_path`): load, command, step and render.

`SimWorld` is the one object that holds a MuJoCo model and its data. Everything that simulates
(the `MujocoBus`, the emulator's `MujocoServoBackend`, `render`, the daemon's `--sim`) goes
through it, so the mapping robot file <-> MJCF is made and checked in one place:

- every joint of the robot file must exist in the model as a hinge joint driven by a position
  actuator (`sim.body_model` adds one where a URDF has none; else a `ConfigError` naming the
  joint and the fix);
- the actuators' control ranges are narrowed to the robot file's limits, so the physics can
  never be commanded past a limit even if a caller skipped the safety layer;
- all arrays in and out are in the robot file's joint order, rad and rad/s;
- time advances by whole physics steps, the remainder of each `step(seconds)` carried to the
  next (one rule for every control rate: 200 Hz over a 2 ms step is 2, 3, 2, 3, ... steps).

Rendering is offscreen (EGL, else OSMesa; `gesture_robot.sim.viewer` picks before MuJoCo is
imported) at 640x480 by default.
"""

from __future__ import annotations

import logging
import math
import threading
from pathlib import Path
from typing import Callable

import numpy as np

from gesture_robot.sim.viewer import ensure_offscreen_context, select_gl_backend

select_gl_backend()
import mujoco  # noqa: E402  (MUJOCO_GL must be set first)

from gesture_robot.description import RobotDescription, load_robot  # noqa: E402
from gesture_robot.errors import ConfigError, GestureRobotError  # noqa: E402
from gesture_robot.paths import sim_dir  # noqa: E402
from gesture_robot.sim import CAMERAS  # noqa: E402
from gesture_robot.sim.body_model import compile_body_model  # noqa: E402

log = logging.getLogger(__name__)

#: The shipped NAO-like MJCF (the model of `robots/nao_sim.toml`).
DEFAULT_MODEL_PATH_NAME = "nao_like.xml"
#: Share of a physics step below which a carried remainder counts as a whole step (float noise:
#: 0.01 s / 0.002 s is 4.999999...).
_STEP_ROUNDING = 1e-9
__all__ = ["CAMERAS", "SimError", "SimWorld", "default_model_path", "load_mjcf"]


class SimError(GestureRobotError):
    """The simulation cannot do what was asked (no GL for rendering, a broken model file)."""


def default_model_path() -> Path:
    return sim_dir() / DEFAULT_MODEL_PATH_NAME


def load_mjcf(path: str | Path | None = None) -> mujoco.MjModel:
    """Compile an MJCF file; a `ConfigError` naming the file when MuJoCo rejects it."""
    model_path = Path(path) if path is not None else default_model_path()
    if not model_path.exists():
        raise ConfigError(
            model_path,
            None,
            "MJCF model file not found",
            f"give an existing .xml or use the shipped {default_model_path()}",
        )
    try:
        return mujoco.MjModel.from_xml_path(str(model_path))
    except ValueError as exc:
        raise ConfigError(model_path, None, f"MuJoCo cannot compile it ({exc})", "fix the MJCF") from exc


class SimWorld:
    """A MuJoCo model and its state, addressed in the robot file's joint order.

    `robot` defaults to `robots/nao_sim.toml`; the model is the robot file's (`robot.model_path`),
    or `model_path` where given. Time advances only through `step` (the caller's
    clock decides: the control loop, the emulator or the renderer), so runs are reproducible.
    A lock makes stepping and reading safe from two threads (control loop and viewer/monitor).
    """

    def __init__(self, robot: RobotDescription | None = None, model_path: str | Path | None = None):
        self.robot = robot if robot is not None else load_robot("nao_sim")
        self.model_path = Path(model_path) if model_path is not None else self.robot.model_path
        self.model = compile_body_model(self.robot, self.model_path)
        self._pending_s = 0.0
        self.data = mujoco.MjData(self.model)
        self.lock = threading.RLock()
        self._qpos_index, self._dof_index, self._actuator_index = self._map_joints()
        self._narrow_control_ranges()
        #: The narrowed control ranges (robot order), read once: goals are clamped into them every
        #: control cycle.
        self._ctrl_low = self.model.actuator_ctrlrange[self._actuator_index, 0].copy()
        self._ctrl_high = self.model.actuator_ctrlrange[self._actuator_index, 1].copy()
        self._speed_buffer = np.zeros(len(self.robot.joints))  # one physics step's |velocity|
        self._gain_kp = self.model.actuator_gainprm[self._actuator_index, 0].copy()
        self._torque_mask = np.ones(len(self.robot.joints), dtype=bool)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self.reset()

    # ------------------------------------------------------------------ mapping
    def _map_joints(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        qpos, dof, act = [], [], []
        for joint in self.robot.joints:
            key = f"joints.{joint.name}"
            joint_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, joint.name)
            if joint_id < 0:
                raise ConfigError(
                    self.robot.path,
                    key,
                    f"joint not found in the MuJoCo model {self.model_path}",
                    "name the model's joints in the robot file, or the robot's own model in `model = ...`",
                )
            if self.model.jnt_type[joint_id] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ConfigError(self.model_path, key, "is not a hinge joint", "make it type='hinge'")
            driving = [
                a
                for a in range(self.model.nu)
                if self.model.actuator_trnid[a, 0] == joint_id
                and self.model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
            ]
            if len(driving) != 1:
                raise ConfigError(
                    self.model_path,
                    key,
                    f"is driven by {len(driving)} actuators, not one",
                    f"give it one <position joint='{joint.name}'/> in <actuator> (or none: one is added)",
                )
            actuator_id = driving[0]
            qpos.append(self.model.jnt_qposadr[joint_id])
            dof.append(self.model.jnt_dofadr[joint_id])
            act.append(actuator_id)
        return np.array(qpos), np.array(dof), np.array(act)

    def _narrow_control_ranges(self) -> None:
        """ctrlrange := intersection of the MJCF joint range and the robot file's limits."""
        ranges = self.model.jnt_range[[self.model.actuator_trnid[a, 0] for a in self._actuator_index]]
        low = np.maximum(ranges[:, 0], self.robot.pos_min)
        high = np.minimum(ranges[:, 1], self.robot.pos_max)
        bad = np.flatnonzero(low >= high)
        if bad.size:
            name = self.robot.joints[bad[0]].name
            raise ConfigError(
                self.robot.path,
                f"joints.{name}",
                f"limits do not overlap the MJCF range {ranges[bad[0]].tolist()}",
                "move the limits inside the simulated joint's range",
            )
        self.model.actuator_ctrlrange[self._actuator_index] = np.stack([low, high], axis=1)
        self.model.actuator_ctrllimited[self._actuator_index] = 1

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.robot.joint_names

    @property
    def control_low(self) -> np.ndarray:
        return self._ctrl_low.copy()

    @property
    def control_high(self) -> np.ndarray:
        return self._ctrl_high.copy()

    @property
    def timestep_s(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    # ------------------------------------------------------------------ state
    def reset(self, joint_angles_rad: np.ndarray | None = None) -> None:
        """Put the robot at rest (or at the given angles), at rest velocity, time 0."""
        angles = self.robot.rest_pose if joint_angles_rad is None else self._checked(joint_angles_rad)
        angles = np.clip(angles, self.control_low, self.control_high)
        with self.lock:
            mujoco.mj_resetData(self.model, self.data)
            self._pending_s = 0.0
            self._peak_speed = np.zeros(len(self.robot.joints))
            self.data.qpos[self._qpos_index] = angles
            self.data.ctrl[self._actuator_index] = angles
            mujoco.mj_forward(self.model, self.data)

    def _checked(self, joint_angles_rad: np.ndarray) -> np.ndarray:
        values = np.asarray(joint_angles_rad, dtype=np.float64)
        if values.shape != (len(self.robot.joints),):
            raise ValueError(
                f"expected {len(self.robot.joints)} joint angles in robot order "
                f"({', '.join(self.joint_names)}), got shape {values.shape}"
            )
        return values

    def set_targets(self, joint_angles_rad: np.ndarray) -> np.ndarray:
        """Set the position actuators' goals (rad, robot order); returns the goals after clamping.

        Non-finite goals are refused (ValueError): the safety layer must never let them through,
        and the physics would diverge on them.
        """
        goals = self._checked(joint_angles_rad)
        if not np.isfinite(goals).all():
            raise ValueError(
                f"non-finite joint goals for {[n for n, g in zip(self.joint_names, goals) if not math.isfinite(g)]}"
            )
        # np.minimum / np.maximum, not np.clip: the same for finite goals (low < high, checked at
        # start), without np.clip's Python-level dispatch, every control cycle.
        goals = np.minimum(np.maximum(goals, self._ctrl_low), self._ctrl_high)
        with self.lock:
            self.data.ctrl[self._actuator_index] = goals
        return goals

    def targets(self) -> np.ndarray:
        with self.lock:
            return self.data.ctrl[self._actuator_index].copy()

    def step(self, seconds: float) -> int:
        """Advance the physics by `seconds`: the whole timesteps due, the remainder carried to the
        next call (so n calls of a period advance n x period within one timestep at any rate); returns
        the steps taken (0 when less than a step is due).

        The largest |joint velocity| seen at any physics step is kept (`peak_joint_speeds`), so a
        check of speed limits misses nothing between control cycles.
        """
        if not seconds > 0.0 or not math.isfinite(seconds):
            return 0
        timestep_s = self.timestep_s
        with self.lock:
            self._pending_s += seconds
            steps = int(self._pending_s / timestep_s + _STEP_ROUNDING)
            self._pending_s = max(0.0, self._pending_s - steps * timestep_s)
            self.step_count(steps)
        return steps

    def peak_joint_speeds(self) -> np.ndarray:
        """(n,) rad/s: the largest |velocity| of each joint at any physics step since `reset`."""
        with self.lock:
            return self._peak_speed.copy()

    def joint_positions(self) -> np.ndarray:
        """(n,) rad, robot order."""
        with self.lock:
            return self.data.qpos[self._qpos_index].copy()

    def joint_velocities(self) -> np.ndarray:
        """(n,) rad/s, robot order."""
        with self.lock:
            return self.data.qvel[self._dof_index].copy()

    def actuator_forces(self) -> np.ndarray:
        """(n,) N m each position actuator applies now, robot order."""
        with self.lock:
            return self.data.actuator_force[self._actuator_index].copy()

    def force_limits(self) -> np.ndarray:
        """(n,) N m, the actuators' force range (symmetric) in robot order."""
        return np.abs(self.model.actuator_forcerange[self._actuator_index]).max(axis=1)

    def set_torque(self, enabled: bool, joint_indices: np.ndarray | list[int] | None = None) -> None:
        """Torque off makes actuators produce no force (a limp joint falls under gravity).

        `joint_indices` (robot order) picks joints; default all. Torque coming on holds the joint
        where it is, as a real servo does, instead of jumping to an old goal.
        """
        picked = np.arange(len(self.robot.joints)) if joint_indices is None else np.asarray(joint_indices, dtype=int)
        actuators = self._actuator_index[picked]
        with self.lock:
            kp = self._gain_kp[picked] if enabled else np.zeros(len(picked))
            self.model.actuator_gainprm[actuators, 0] = kp
            self.model.actuator_biasprm[actuators, 1] = -kp
            if enabled:
                here = self.data.qpos[self._qpos_index[picked]]
                self.data.ctrl[actuators] = np.clip(here, self.control_low[picked], self.control_high[picked])
            self._torque_mask[picked] = enabled

    def step_count(self, steps: int) -> None:
        """Advance exactly `steps` physics timesteps (0 is allowed), keeping the speed peaks."""
        dofs, model, data, speed = self._dof_index, self.model, self.data, self._speed_buffer
        with self.lock:
            peak, qvel = self._peak_speed, data.qvel  # a view of MjData's own buffer, valid for the data's life
            for _ in range(steps):
                mujoco.mj_step(model, data)
                np.take(qvel, dofs, out=speed)  # into one buffer: no arrays made per physics step
                np.maximum(peak, np.abs(speed, out=speed), out=peak)

    @property
    def torque_enabled(self) -> np.ndarray:
        """(n,) bool, robot order."""
        return self._torque_mask.copy()

    # ------------------------------------------------------------------ rendering
    def renderer(self, width: int = 640, height: int = 480) -> mujoco.Renderer:
        """An offscreen renderer of this size (made once, reused)."""
        key = (width, height)
        if key not in self._renderers:
            ensure_offscreen_context()
            # Each renderer makes its own GL context from the model's offscreen buffer size.
            self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
            self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
            try:
                self._renderers[key] = mujoco.Renderer(self.model, height=height, width=width)
            except Exception as exc:  # GL backends raise assorted types (ImportError, RuntimeError, GLError)
                raise SimError(
                    f"cannot render offscreen with MUJOCO_GL={select_gl_backend()!r} ({exc}); "
                    "set MUJOCO_GL=egl or MUJOCO_GL=osmesa before starting, and install "
                    "libegl1 / libosmesa6"
                ) from exc
        return self._renderers[key]

    def camera_id(self, camera: str) -> int:
        camera_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if camera_id < 0:
            raise ConfigError(
                self.model_path, f"camera {camera}", "no such camera", f"use one of: {', '.join(CAMERAS)}"
            )
        return camera_id

    def render(
        self,
        camera: str | mujoco.MjvCamera = "front",
        width: int = 640,
        height: int = 480,
        decorate: Callable[[mujoco.MjvScene], None] | None = None,
    ) -> np.ndarray:
        """(height, width, 3) uint8 RGB frame of the current state from a named or free camera.

        `decorate(scene)` may add extra geoms (e.g. a skeleton beside the robot) before drawing.
        """
        renderer = self.renderer(width, height)
        cam = self.camera_id(camera) if isinstance(camera, str) else camera
        with self.lock:
            renderer.update_scene(self.data, camera=cam)
        if decorate is not None:
            decorate(renderer.scene)
        return renderer.render()

    def close(self) -> None:
        """Free the GL contexts (safe to call twice)."""
        for renderer in self._renderers.values():
            try:
                renderer.close()
            except Exception as exc:  # OSMesa's free() raises on some MuJoCo builds; nothing to recover
                log.debug("renderer close: %s", exc)
        self._renderers.clear()

    def __enter__(self) -> "SimWorld":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

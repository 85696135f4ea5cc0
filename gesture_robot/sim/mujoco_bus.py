"""`MujocoBus`: the simulated robot behind the same `ServoBus` interface as a real servo bus.

Simulated time is advanced by the control loop itself: each `write_goals` sets the position
actuators' goals and steps the physics by one control period, so the runtime, the safety layer
and the recorder see exactly what they would see on hardware (a goal per cycle, present
positions that lag behind it) but a run is reproducible and may go faster than real time.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from gesture_robot.description import RobotDescription
from gesture_robot.errors import BusError
from gesture_robot.ranges import control_period_ok, control_period_range_s
from gesture_robot.robot.bus import ServoBus, ServoHealth, ServoInfo
from gesture_robot.sim.world import SimWorld

log = logging.getLogger(__name__)

#: What a scan reports as the model of a simulated joint (no real servo model number).
SIM_MODEL_NUMBER = 0


class MujocoBus(ServoBus):
    """A `ServoBus` whose servos are the position actuators of a `SimWorld`.

    `world` may be shared (e.g. with a viewer or a renderer); by default one is made on `open()`
    from `model_path` (default: the robot file's own model, `robot.model_path`). Servo "ids" in `scan` are 1-based joint
    indices in robot order. Goals are clamped to the robot file's limits by the world's control
    ranges, as a real bus clamps to the servo's limit registers.
    """

    def __init__(
        self,
        robot: RobotDescription,
        world: SimWorld | None = None,
        *,
        control_period_s: float,
        model_path: str | Path | None = None,
    ):
        super().__init__(robot)
        if not control_period_ok(control_period_s):
            shortest, longest = control_period_range_s()
            raise BusError(
                f"control period {control_period_s} s is outside {shortest:g}..{longest:g} s; "
                "set [control] rate_hz inside the range config/default.toml gives"
            )
        self.control_period_s = float(control_period_s)
        self._model_path = model_path
        self._world = world
        self._lock = threading.Lock()
        self._open = False

    @property
    def world(self) -> SimWorld:
        """The simulated world (made on `open()`); a `BusError` before that."""
        if self._world is None:
            raise BusError("the MuJoCo bus is not open; call open() first")
        return self._world

    def open(self) -> None:
        if self._open:
            return
        if self._world is None:
            self._world = SimWorld(self.robot, self._model_path)
        elif self._world.joint_names != self.robot.joint_names:
            raise BusError(
                f"the shared SimWorld was made for joints {self._world.joint_names}, "
                f"not this robot file's {self.robot.joint_names}; make one SimWorld per robot file"
            )
        self._open = True
        log.info(
            "MuJoCo bus open: %d joints, %.0f Hz control, %.1f ms physics step",
            len(self.robot.joints),
            1.0 / self.control_period_s,
            1e3 * self._world.timestep_s,
        )

    def close(self) -> None:
        if not self._open:
            return
        with self._lock:
            self.world.set_torque(False)
            self._open = False
            self.torque_off_confirmed = True

    def _require_open(self) -> SimWorld:
        if not self._open:
            raise BusError("the MuJoCo bus is not open; call open() first")
        return self.world

    def scan(self, ids: Iterable[int] | None = None) -> list[ServoInfo]:
        world = self._require_open()
        positions = world.joint_positions()
        wanted = set(ids) if ids is not None else None
        return [
            ServoInfo(
                servo_id=i + 1,
                model_number=SIM_MODEL_NUMBER,
                model_name="MuJoCo position actuator",
                joint_name=name,
                position_rad=float(positions[i]),
            )
            for i, name in enumerate(self.joint_names)
            if wanted is None or i + 1 in wanted
        ]

    def enable_torque(self, enabled: bool) -> None:
        with self._lock:
            self._require_open().set_torque(enabled)

    def write_goals(self, goal_rad: np.ndarray, not_after_s: float | None = None) -> bool:
        """Set the goals (rad, robot order) and step the physics one control period.

        False (and a failed write counted) for a wrong shape or a non-finite goal: nothing of it
        reaches the actuators, as a real bus would drop a corrupt packet.
        """
        world = self._require_open()
        goals = np.asarray(goal_rad, dtype=np.float64)
        if goals.shape != (len(self.robot.joints),) or not np.isfinite(goals).all():
            self.stats.failed_writes += 1
            log.warning(
                "MuJoCo bus: refused goals of shape %s (finite: %s)",
                goals.shape,
                bool(np.all(np.isfinite(goals))) if goals.size else "n/a",
            )
            return False
        with self._lock:
            world.set_targets(goals)
            world.step(self.control_period_s)
            self.stats.writes += 1
        return True

    def read_positions(self, not_after_s: float | None = None) -> np.ndarray:
        world = self._require_open()
        self.stats.reads += 1
        return world.joint_positions()

    def read_health(self) -> list[ServoHealth]:
        world = self._require_open()
        load = world.actuator_forces() / world.force_limits()
        return [
            ServoHealth(joint_name=name, load_fraction=float(np.clip(fraction, -1.0, 1.0)))
            for name, fraction in zip(self.joint_names, load)
        ]

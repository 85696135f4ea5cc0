"""Per-joint limits the safety layer enforces: position, velocity, acceleration, jerk.

A small value object so the limiter can be driven from a robot file or, in tests, from any
valid limits. Arrays are (n,) float64 in robot joint order; units rad, rad/s, rad/s^2, rad/s^3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesture_robot.description import RobotDescription
from gesture_robot.errors import SafetyError


@dataclass(frozen=True)
class JointLimits:
    """Limits of n joints; `validate()` refuses anything the limiter could not honour."""

    pos_min: np.ndarray
    pos_max: np.ndarray
    vel_max: np.ndarray
    acc_max: np.ndarray
    jerk_max: np.ndarray
    names: tuple[str, ...] = ()

    @classmethod
    def from_robot(cls, robot: RobotDescription) -> "JointLimits":
        return cls(robot.pos_min, robot.pos_max, robot.vel_max, robot.acc_max, robot.jerk_max, robot.joint_names)

    @property
    def size(self) -> int:
        return int(self.pos_min.shape[0])

    def name(self, i: int) -> str:
        return self.names[i] if i < len(self.names) else f"joint {i}"

    def validate(self) -> "JointLimits":
        arrays = {"pos_min": self.pos_min, "pos_max": self.pos_max, "vel_max": self.vel_max,
                  "acc_max": self.acc_max, "jerk_max": self.jerk_max}
        for key, values in arrays.items():
            if values.shape != (self.size,):
                raise SafetyError(f"limits: {key} has shape {values.shape}, expected ({self.size},)")
            if not np.isfinite(values).all():
                raise SafetyError(f"limits: {key} of {self.name(int(np.argmin(np.isfinite(values))))} is not finite; "
                                  "every limit must be a finite number")
        for key in ("vel_max", "acc_max", "jerk_max"):
            bad = np.flatnonzero(arrays[key] <= 0)
            if bad.size:
                raise SafetyError(f"limits: {key} of {self.name(int(bad[0]))} is {arrays[key][bad[0]]}; "
                                  "it must be above zero")
        bad = np.flatnonzero(self.pos_min >= self.pos_max)
        if bad.size:
            i = int(bad[0])
            raise SafetyError(f"limits: {self.name(i)} has pos_min {self.pos_min[i]} >= pos_max {self.pos_max[i]}; "
                              "fix the robot file's min_rad/max_rad")
        return self

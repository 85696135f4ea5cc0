"""The safety layer: the only path from targets to a servo bus.

`MotionLimiter` clamps, drops non-finite targets and enforces velocity, acceleration and jerk
limits (Ruckig plus an exact final guard); `GestureController` on top turns 20 fps gesture
frames into control-rate commands with rest-pose blending and an amplitude knob.
"""

from gesture_robot.control.controller import GestureController
from gesture_robot.control.limiter import LimiterOutput, LimiterStats, MotionLimiter
from gesture_robot.control.limits import JointLimits

__all__ = ["GestureController", "JointLimits", "LimiterOutput", "LimiterStats", "MotionLimiter"]

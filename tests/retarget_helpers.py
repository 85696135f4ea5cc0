"""Model motion retargeted onto a shipped body, for tests that judge what the robot then shows."""

from __future__ import annotations

import numpy as np

from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.retarget import Retargeter


def retargeted(
    name: str, positions: np.ndarray, joint_names: tuple[str, ...]
) -> tuple[RobotDescription, Retargeter, np.ndarray]:
    """Robot `name`'s joint angles (T, N) for the motion `positions` (T, J, 3) of a skeleton with
    `joint_names`, with the robot and the retargeter that made them: the quality figures
    (`retarget.quality`) read all three."""
    robot = load_robot(name)
    retargeter = Retargeter.for_skeleton(robot, joint_names)
    angles, _ = retargeter.sequence(positions)
    return robot, retargeter, angles

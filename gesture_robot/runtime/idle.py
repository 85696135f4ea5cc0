"""Subtle idle motion for silence (`[control] idle = "breathe"`, `--idle breathe`).

Why: a robot frozen at rest between utterances looks switched off. A slow sway at a resting
breathing rate (0.25 Hz = 15 breaths per minute, inside the 12-20 per minute of a resting adult,
as textbooks of physiology give it), a few hundredths of a radian on the shoulders, elbows and
head, keeps it looking attentive without reading as a gesture. The frames go through the same
controller and safety layer as gestures, so every limit still holds.
"""

from __future__ import annotations

import math

import numpy as np

from gesture_robot.description import RobotDescription

BREATH_HZ = 0.25
#: Peak excursion (rad) per joint; joints not listed stay at rest.
SWAY_RAD = {"LShoulderPitch": 0.04, "RShoulderPitch": 0.04, "LElbowRoll": -0.03, "RElbowRoll": 0.03,
            "HeadPitch": 0.02, "HeadYaw": 0.015}


class IdleMotion:
    """`frame(t_s) -> angles (n,)`: rest plus the sway at time `t_s`, clipped to the limits."""

    def __init__(self, robot: RobotDescription):
        self.rest = robot.rest_pose
        self.amplitude = np.array([SWAY_RAD.get(name, 0.0) for name in robot.joint_names])
        # The head sways a quarter period behind the arms, so the motion does not look mechanical.
        self.phase = np.array([math.pi / 2 if name.startswith("Head") else 0.0 for name in robot.joint_names])
        self.pos_min, self.pos_max = robot.pos_min, robot.pos_max

    def frame(self, t_s: float) -> np.ndarray:
        sway = self.amplitude * np.sin(2 * math.pi * BREATH_HZ * t_s - self.phase)
        return np.clip(self.rest + sway, self.pos_min, self.pos_max)

"""Retargeter: human skeleton positions -> robot joint angles inside the robot's limits.

`frame(positions (J, 3)) -> angles (n,)` per model frame (stateful: singular poses keep the
previous angle), `sequence(positions (T, J, 3)) -> (T, n)` for a whole file. Output is in robot
joint order (the robot file's) and inside its position limits via the soft limits of
`soft_limits`. The safety layer (`gesture_robot.control`) still clamps and rate-limits after
this; retargeting only makes the motion fit.
"""

from __future__ import annotations

import logging

import numpy as np

from gesture_robot.description import RobotDescription
from gesture_robot.errors import ConfigError
from gesture_robot.retarget.ik import NaoIK
from gesture_robot.retarget.mapping import SkeletonMapping, find_mapping
from gesture_robot.retarget.nao_kinematics import ANGLE_INDEX
from gesture_robot.retarget.soft_limits import SoftLimits

log = logging.getLogger(__name__)


class Retargeter:
    """Analytic IK + soft limits for one robot and one skeleton.

    `mapping` must be bound to the skeleton's joint order (`find_mapping(joint_names)` does
    that; the shipped `trinity46` mapping already is). A robot file may list any subset of the
    14 NAO-like joints; the IK computes all 14 and the robot's are picked in its order.
    """

    def __init__(self, robot: RobotDescription, mapping: SkeletonMapping):
        if mapping.joint_names is None:
            raise ConfigError(None, "mapping", f"mapping '{mapping.name}' has no joint order",
                              "get it with find_mapping(joint_names) or mapping.bind(joint_names)")
        self.robot = robot
        self.mapping = mapping
        self.joint_names = mapping.joint_names
        self.soft_limits = SoftLimits.from_robot(robot)
        self._columns = np.array([ANGLE_INDEX[name] for name in robot.joint_names], dtype=np.intp)
        # The IK starts from the human pose that maps onto the robot's rest pose, so a singular
        # first frame holds "rest" rather than zero.
        initial_human = np.zeros(len(ANGLE_INDEX))
        initial_human[self._columns] = self._rest_in_human_terms()
        self.ik = NaoIK(mapping.indices(self.joint_names), initial_human)
        self.last_human_angles = initial_human.copy()
        self.non_finite_frames = 0
        self._frame_shape = (len(self.joint_names), 3)

    @classmethod
    def for_skeleton(cls, robot: RobotDescription, joint_names: tuple[str, ...] | list[str],
                     mapping_name: str | None = None) -> "Retargeter":
        """Find the shipped mapping for these joint names (or the named one) and build a retargeter."""
        return cls(robot, find_mapping(joint_names, mapping_name))

    def _rest_in_human_terms(self) -> np.ndarray:
        soft = self.soft_limits
        gain = np.where(np.abs(soft.gain) > 1e-9, soft.gain, 1.0)
        return soft.rest - soft.offset / gain

    def _check_shape(self, positions: np.ndarray, leading: tuple[int, ...]) -> None:
        expected = (*leading, len(self.joint_names), 3)
        if positions.shape != expected:
            raise ConfigError(None, "positions", f"shape {positions.shape} does not match the skeleton "
                              f"'{self.mapping.name}' ({len(self.joint_names)} joints x 3)",
                              "pass positions (J, 3) per frame from a model with this skeleton")

    def frame(self, positions: np.ndarray) -> np.ndarray:
        """One pose (J, 3), any units -> robot angles (n,) rad in robot joint order."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.shape != self._frame_shape:
            self._check_shape(positions, ())
        human = self.ik.solve(positions)
        if not self.ik.last_frame_finite:
            self.non_finite_frames += 1
            if self.non_finite_frames == 1:
                log.warning("retarget: non-finite joint positions; holding the previous angles")
        self.last_human_angles = human
        return self.soft_limits.apply(human[self._columns])

    def human_angles(self, human: np.ndarray) -> np.ndarray:
        """The raw IK angles (14,) or (T, 14) picked in robot joint order (for plots and tests)."""
        return np.asarray(human)[..., self._columns]

    def sequence(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T, J, 3) -> (robot angles (T, n), raw human angles (T, n) in robot order)."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.ndim != 3:
            raise ConfigError(None, "positions", f"expected (frames, joints, 3), got shape {positions.shape}",
                              "pass a motion of shape (T, J, 3)")
        self._check_shape(positions, (positions.shape[0],))
        human = np.empty((positions.shape[0], len(ANGLE_INDEX)))
        for t, pose in enumerate(positions):
            human[t] = self.ik.solve(pose)
        human_robot_order = human[:, self._columns]
        return self.soft_limits.apply(human_robot_order), human_robot_order

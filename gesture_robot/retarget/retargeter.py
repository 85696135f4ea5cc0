"""Retargeter: human skeleton positions -> robot joint angles inside the robot's limits.

`frame(positions (J, 3)) -> angles (n,)` per model frame (stateful: the solve is warm-started
from the previous frame and singular poses keep the previous angle), `sequence(positions
(T, J, 3)) -> (T, n)` for a whole file. The human's directions (`human_pose`) are matched on the
robot's own model (`chain_solver`: the robot file's `[chains]` on its MJCF / URDF), so one
retargeter serves every robot. Output is in robot joint order (the robot file's) and inside its
position limits via the soft limits of `soft_limits`. The safety layer (`gesture_robot.control`)
still clamps and rate-limits after this; retargeting only makes the motion fit.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from gesture_robot.description import RobotDescription
from gesture_robot.errors import ConfigError
from gesture_robot.retarget.chain_solver import ChainSolver
from gesture_robot.retarget.human_pose import HumanPoseReader
from gesture_robot.retarget.limb_range import LimbRanges
from gesture_robot.retarget.mapping import SkeletonMapping, find_mapping
from gesture_robot.retarget.neutral import CHECKPOINT_FIX, PROVENANCE_KEY, neutral_from_table, stored_neutral
from gesture_robot.retarget.neutral_fit import neutral_from_motion
from gesture_robot.retarget.soft_limits import SoftLimits

log = logging.getLogger(__name__)


class SkeletonModel(Protocol):
    """What a retargeter reads of a model (`model.protocol.PoseModel` has it): its skeleton's joints,
    its training data's mean pose and its checkpoint's provenance (where a stored neutral is)."""

    @property
    def joint_names(self) -> Sequence[str]: ...

    @property
    def mean_pose(self) -> np.ndarray: ...

    @property
    def provenance(self) -> Mapping[str, Any]: ...


class Retargeter:
    """Direction matching on the robot's model + soft limits, for one robot and one skeleton.

    `mapping` must be bound to the skeleton's joint order (`find_mapping(joint_names)` does
    that; the shipped `trinity46` mapping already is).
    """

    def __init__(self, robot: RobotDescription, mapping: SkeletonMapping):
        if mapping.joint_names is None:
            raise ConfigError(
                None,
                "mapping",
                f"mapping '{mapping.name}' has no joint order",
                "get it with find_mapping(joint_names) or mapping.bind(joint_names)",
            )
        self.robot = robot
        self.mapping = mapping
        self.joint_names = mapping.joint_names
        self.soft_limits = SoftLimits.from_robot(robot)
        neutral = mapping.neutral
        self.reader = HumanPoseReader(mapping.indices(self.joint_names), mapping.up_axis, neutral)
        # The solve starts from the human pose that maps onto the robot's rest pose, so a
        # singular first frame holds "rest" rather than zero.
        initial_human = self._rest_in_human_terms()
        spread = neutral.head_spread_rad if neutral is not None else None
        self.solver = ChainSolver(robot, self.soft_limits, initial_human, spread)
        # The dataset's usual limb extremes scaled into the soft knees, off the limits (limb_range); None: as solved.
        limbs = neutral.limbs if neutral is not None else ()
        self.limb_ranges = LimbRanges.calibrate(self.solver, self.soft_limits, limbs) if limbs else None
        self.last_human_angles = initial_human.copy()
        self.non_finite_frames = 0
        self._frame_shape = (len(self.joint_names), 3)

    @classmethod
    def for_skeleton(
        cls,
        robot: RobotDescription,
        joint_names: tuple[str, ...] | list[str],
        mapping_name: str | None = None,
        neutral_pose: np.ndarray | None = None,
        dataset_neutral: Any = None,
    ) -> "Retargeter":
        """Find the shipped mapping for these joint names (or the named one) and build a retargeter.

        For a model, its skeleton's neutral (`neutral.py`) is, first, `dataset_neutral`: the table
        `gesture-robot train` stored in its checkpoint (`neutral.stored_neutral(model.provenance)`),
        measured on the very motion the model learned to imitate, whole (lean, tilt, head spread,
        limbs); then the mapping file's `[neutral]`, another dataset's of that skeleton (trinity46's,
        from the published model's data: what a model imported or trained before tables were stored
        has, as it had); then `neutral_pose` (J, 3), e.g. the model's `mean_pose` (its training
        data's mean), which gives lean and head tilt only: one averaged pose has no spread, so the
        head's and limbs' ranges stay uncalibrated. A bad stored table is a `ConfigError` naming the
        provenance key."""
        mapping = find_mapping(joint_names, mapping_name)
        if dataset_neutral is not None:
            neutral = neutral_from_table(dataset_neutral, None, PROVENANCE_KEY, CHECKPOINT_FIX)
            mapping = mapping.with_neutral(neutral)
        elif mapping.neutral is None and neutral_pose is not None:
            source = "the mean pose given for this skeleton"
            mapping = mapping.with_neutral(neutral_from_motion(mapping, neutral_pose[None], source, spread=False))
        return cls(robot, mapping)

    @classmethod
    def for_model(cls, robot: RobotDescription, model: SkeletonModel) -> "Retargeter":
        """The retargeter for a model's output: its skeleton's mapping and neutral (`for_skeleton`: the
        neutral its checkpoint stores, else the mapping's, else its mean pose's)."""
        neutral = stored_neutral(model.provenance)
        return cls.for_skeleton(robot, tuple(model.joint_names), neutral_pose=model.mean_pose, dataset_neutral=neutral)

    def _rest_in_human_terms(self) -> np.ndarray:
        soft = self.soft_limits
        gain = np.where(np.abs(soft.gain) > 1e-9, soft.gain, 1.0)
        return soft.rest - soft.offset / gain

    def _check_shape(self, positions: np.ndarray, leading: tuple[int, ...]) -> None:
        expected = (*leading, len(self.joint_names), 3)
        if positions.shape != expected:
            raise ConfigError(
                None,
                "positions",
                f"shape {positions.shape} does not match the skeleton "
                f"'{self.mapping.name}' ({len(self.joint_names)} joints x 3)",
                "pass positions (J, 3) per frame from a model with this skeleton",
            )

    def _human(self, positions: np.ndarray) -> np.ndarray:
        """The raw solved angles (n,) of one pose, robot order (the previous ones if it is not finite); the
        skeleton's limb swings are scaled into the robot's range first where the mapping has them."""
        directions = self.reader.read(positions)
        if directions is None:
            self.non_finite_frames += 1
            if self.non_finite_frames == 1:
                log.warning("retarget: non-finite joint positions; holding the previous angles")
            return self.last_human_angles.copy()
        if self.limb_ranges is not None:
            directions = self.limb_ranges.compress(directions)
        self.last_human_angles = self.solver.solve(directions)
        return self.last_human_angles

    def frame(self, positions: np.ndarray) -> np.ndarray:
        """One pose (J, 3), any units -> robot angles (n,) rad in robot joint order."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.shape != self._frame_shape:
            self._check_shape(positions, ())
        return self.soft_limits.apply(self._human(positions))

    def sequence(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T, J, 3) -> (robot angles (T, n), raw solved angles (T, n), both in robot order)."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.ndim != 3:
            raise ConfigError(
                None,
                "positions",
                f"expected (frames, joints, 3), got shape {positions.shape}",
                "pass a motion of shape (T, J, 3)",
            )
        self._check_shape(positions, (positions.shape[0],))
        human = np.array([self._human(pose) for pose in positions]).reshape(positions.shape[0], len(self.robot.joints))
        return self.soft_limits.apply(human), human

"""Retargeting: human skeleton joint positions -> NAO-like robot joint angles within limits.

`SkeletonMapping` says which skeleton joints are which (shipped: `trinity46`, `takeuchi64`),
`NaoIK` is the analytic IK in the torso frame, `SoftLimits` fits the angles into the robot's
range, `Retargeter` puts them together.
"""

from gesture_robot.retarget.ik import NaoIK
from gesture_robot.retarget.mapping import MAPPINGS, TRINITY46_JOINT_NAMES, SkeletonMapping, find_mapping
from gesture_robot.retarget.nao_kinematics import NAO_ANGLE_NAMES, nao_skeleton_positions
from gesture_robot.retarget.retargeter import Retargeter
from gesture_robot.retarget.soft_limits import SoftLimits, soft_clip

__all__ = ["NaoIK", "MAPPINGS", "TRINITY46_JOINT_NAMES", "SkeletonMapping", "find_mapping", "NAO_ANGLE_NAMES",
           "nao_skeleton_positions", "Retargeter", "SoftLimits", "soft_clip"]

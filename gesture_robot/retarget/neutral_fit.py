"""A skeleton's neutral measured from its motion (`neutral.SkeletonNeutral`'s figures).

Apart from `neutral` because measuring reads the motion with `human_pose.HumanPoseReader`, which
itself applies a neutral: the neutral is below the reader, the measurement above it.
"""

from __future__ import annotations

import numpy as np

from gesture_robot.retarget.human_pose import HumanPoseReader
from gesture_robot.retarget.mapping import SkeletonMapping
from gesture_robot.retarget.neutral import SkeletonNeutral, tilts

#: The share of frames whose head tilt the spread covers.
SPREAD_PERCENTILE = 98.0


def neutral_from_motion(
    mapping: SkeletonMapping, positions: np.ndarray, source: str, spread: bool = True
) -> SkeletonNeutral:
    """The neutral of `mapping`'s skeleton (bound to its joint order) from motion (T, J, 3).

    `spread=False` (a single mean pose, as a checkpoint stores) leaves the head's range unset."""
    joint_names = mapping.joint_names
    if joint_names is None:
        raise ValueError(f"mapping {mapping.name!r} is not bound to a joint order (SkeletonMapping.bind)")
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, len(joint_names), 3)
    plain = HumanPoseReader(mapping.indices(joint_names), mapping.up_axis)
    spines = [d.spine for d in map(plain.read, positions) if d is not None and d.spine is not None]
    if not spines:
        raise ValueError("no frame of the motion has a defined spine")
    lean = tilts(np.array(spines))
    spine_lean = (float(np.median(lean[:, 0])), float(np.median(lean[:, 1])))
    upright = HumanPoseReader(
        mapping.indices(joint_names), mapping.up_axis, SkeletonNeutral(spine_lean, (0.0, 0.0), None, "")
    )
    heads = [d.head for d in map(upright.read, positions) if d is not None and d.head is not None]
    head = tilts(np.array(heads))
    head_tilt = (float(np.median(head[:, 0])), float(np.median(head[:, 1])))
    head_spread = None
    if spread:
        level = SkeletonNeutral(spine_lean, head_tilt, None, "").head_correction()
        around = np.abs(tilts(np.array(heads) @ level.T))
        head_spread = (
            float(np.percentile(around[:, 0], SPREAD_PERCENTILE)),
            float(np.percentile(around[:, 1], SPREAD_PERCENTILE)),
        )
    return SkeletonNeutral(spine_lean, head_tilt, head_spread, source)

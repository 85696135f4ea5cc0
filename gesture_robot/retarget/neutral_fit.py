"""A skeleton's neutral measured from its motion (`neutral.SkeletonNeutral`'s figures).

Apart from `neutral` because measuring reads the motion with `human_pose.HumanPoseReader`, which
itself applies a neutral: the neutral is below the reader, the measurement above it.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np

from gesture_robot.errors import ConfigError
from gesture_robot.retarget.human_pose import HumanDirections, HumanPoseReader
from gesture_robot.retarget.mapping import SkeletonMapping, find_mapping
from gesture_robot.retarget.neutral import BEARINGS, LimbSpread, SkeletonNeutral, rotations_between, swing_from, tilts

log = logging.getLogger(__name__)

#: The share of frames whose head tilt the spread covers, and of those swinging each way whose
#: limb swing the reach covers (so about 2 % of a dataset's frames pass a limb's reach).
SPREAD_PERCENTILE = 98.0
LIMB_PERCENTILE = 98.0
#: The most frames of a training split `training_neutral` reads (50 min at 20 fps).
TRAINING_FRAMES = 60_000


def neutral_from_motion(
    mapping: SkeletonMapping, positions: np.ndarray, source: str, spread: bool = True
) -> SkeletonNeutral:
    """The neutral of `mapping`'s skeleton (bound to its joint order) from motion (T, J, 3).

    `spread=False` (a single mean pose, as a checkpoint stores) leaves the head's and limbs' ranges unset."""
    joint_names = _joint_names(mapping)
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
    if not spread:
        return SkeletonNeutral(spine_lean, head_tilt, None, source)
    level = SkeletonNeutral(spine_lean, head_tilt, None, "").head_correction()
    around = np.abs(tilts(np.array(heads) @ level.T))
    head_spread = (
        float(np.percentile(around[:, 0], SPREAD_PERCENTILE)),
        float(np.percentile(around[:, 1], SPREAD_PERCENTILE)),
    )
    return SkeletonNeutral(spine_lean, head_tilt, head_spread, source, limb_spreads(mapping, positions, spine_lean))


def training_neutral(joint_names: Sequence[str], motions: Sequence[np.ndarray], dataset: str) -> dict[str, Any] | None:
    """The whole neutral (`neutral_from_motion`) of a training split's motions (each (T, J, 3), joints
    in `joint_names` order) of `dataset` (its name), as the table a checkpoint stores
    (`neutral.PROVENANCE_KEY`); None where no shipped mapping fits the skeleton or no frame has a
    spine (nothing to retarget with: logged). At most `TRAINING_FRAMES` frames, evenly spread, are
    read: medians and 98th percentiles are as well found from those, and the reading (0.35 ms a
    frame on this project's machine) stays seconds for a dataset of many hours."""
    try:
        mapping = find_mapping(tuple(joint_names))
        positions = np.concatenate([np.asarray(m, dtype=np.float64) for m in motions])
        every = -(-positions.shape[0] // TRAINING_FRAMES)
        read = f", 1 in {every} read" if every > 1 else ""
        source = f"{dataset}: the training split's {positions.shape[0]} frames{read} (gesture-robot train)"
        return neutral_from_motion(mapping, positions[::every], source).as_table()
    except (ConfigError, ValueError) as exc:
        log.info("no skeleton neutral stored with the model (%s)", exc)
        return None


def limb_spreads(
    mapping: SkeletonMapping, positions: np.ndarray, spine_lean_rad: tuple[float, float]
) -> tuple[LimbSpread, ...]:
    """Each limb direction's usual direction and reach per bearing (`neutral.LimbSpread`) in motion
    (T, J, 3), read in the torso frame that the lean `spine_lean_rad` sets upright (the limb's
    frames where they are defined; a limb defined in no frame is left out)."""
    joint_names = _joint_names(mapping)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, len(joint_names), 3)
    reader = HumanPoseReader(
        mapping.indices(joint_names), mapping.up_axis, SkeletonNeutral(spine_lean_rad, (0.0, 0.0), None, "")
    )
    frames = [d for d in map(reader.read, positions) if d is not None]
    found = []
    spines = np.array([d.spine for d in frames if d.spine is not None]).reshape(-1, 3)
    if spines.size:
        found.append(_spread("spine", spines))
    for side in ("left", "right"):
        arms = [_arm(d, side) for d in frames]
        pairs = [(u, f) for u, f in arms if u is not None and f is not None]
        if not pairs:
            continue
        uppers, fores = (np.array(column) for column in zip(*pairs))
        upper = _spread(f"{side}_upper", uppers)
        # The forearm in the upper arm's frame: the upper arm's swing from its usual direction taken back.
        back = rotations_between(np.array(upper.direction), uppers).transpose(0, 2, 1)
        found += [upper, _spread(f"{side}_fore", np.einsum("tij,tj->ti", back, fores))]
    return tuple(found)


def _arm(d: HumanDirections, side: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    arm = d.left if side == "left" else d.right
    return arm.upper, arm.fore


def _spread(limb: str, units: np.ndarray) -> LimbSpread:
    """The usual direction (the normalised per-axis median) of unit vectors (T, 3) and, per bearing
    around it, the percentile of the swing's size over the frames that swing towards that bearing."""
    median = np.median(units, axis=0)
    direction = median / np.linalg.norm(median)
    swing = swing_from(direction, units)
    size = np.hypot(swing[:, 0], swing[:, 1])
    step = 2.0 * np.pi / BEARINGS
    nearest = np.rint(np.arctan2(swing[:, 1], swing[:, 0]) / step).astype(np.intp) % BEARINGS
    reach = [
        float(np.percentile(size[nearest == b], LIMB_PERCENTILE)) if (nearest == b).any() else 0.0
        for b in range(BEARINGS)
    ]
    return LimbSpread(limb, (float(direction[0]), float(direction[1]), float(direction[2])), tuple(reach))


def _joint_names(mapping: SkeletonMapping) -> tuple[str, ...]:
    if mapping.joint_names is None:
        raise ValueError(f"mapping {mapping.name!r} is not bound to a joint order (SkeletonMapping.bind)")
    return mapping.joint_names

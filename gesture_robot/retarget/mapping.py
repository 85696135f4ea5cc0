"""Which joints of a human skeleton play which part in retargeting, found by joint names.

The model's output is a set of named 3D points. Retargeting only needs a few of them (hips and
upper spine for the torso's up axis, the shoulder joints for its side axis, elbows, wrists,
knuckles, finger tips, neck and head); a `SkeletonMapping` names them, so no code depends on
joint indices. Two mappings are shipped:

- `trinity46`: the 46-joint skeleton of the published IVA'19 English model (Trinity
  Speech-Gesture data; order and meaning from the reference README: "RightArm" is the shoulder
  joint, "RightForeArm" the elbow, "RightHand" the wrist; Y up, facing -Z).
- `takeuchi64`: the paper's Japanese data (Takeuchi et al. 2017), recorded with a Noitom
  Perception Neuron suit whose BVH names the hand's palm bones "RightInHandIndex" etc. and has
  no "Spine3"; its upper spine joint is "Spine2".

Mapping by names (not by skeleton name) lets any skeleton with these names work.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gesture_robot.errors import ConfigError


@dataclass(frozen=True)
class ArmJoints:
    """Joint names of one arm, shoulder to finger tips.

    `index_knuckle` / `pinky_knuckle` give the hand's across-the-palm direction (wrist yaw);
    `finger_chains` are (knuckle, tip) pairs whose bend gives hand open/close. Either may be
    empty for skeletons without fingers; then wrist yaw and hand stay at their previous value.
    """

    shoulder: str
    elbow: str
    wrist: str
    index_knuckle: str | None = None
    pinky_knuckle: str | None = None
    finger_chains: tuple[tuple[str, str], ...] = ()

    def names(self) -> tuple[str, ...]:
        extra = [n for n in (self.index_knuckle, self.pinky_knuckle) if n]
        chains = [n for pair in self.finger_chains for n in pair]
        return (self.shoulder, self.elbow, self.wrist, *extra, *chains)


@dataclass(frozen=True)
class SkeletonMapping:
    """The roles of skeleton joints. `spine_upper - hips` is the torso's up axis."""

    name: str
    hips: str
    spine_upper: str
    neck: str
    head: str
    left: ArmJoints
    right: ArmJoints
    #: The skeleton's joint order (rows of a positions array), when known; see `bind`.
    joint_names: tuple[str, ...] | None = None

    def bind(self, joint_names: tuple[str, ...] | list[str]) -> "SkeletonMapping":
        """This mapping for a skeleton with rows in `joint_names` order (checked: all present)."""
        self.indices(joint_names)
        return replace(self, joint_names=tuple(joint_names))

    def required_names(self) -> tuple[str, ...]:
        """Every joint name this mapping reads."""
        return (self.hips, self.spine_upper, self.neck, self.head, *self.left.names(), *self.right.names())

    def missing(self, joint_names: tuple[str, ...] | list[str]) -> list[str]:
        present = set(joint_names)
        return [n for n in self.required_names() if n not in present]

    def indices(self, joint_names: tuple[str, ...] | list[str]) -> "MappingIndices":
        """Resolve names to row indices of a (J, 3) positions array with these `joint_names`."""
        missing = self.missing(joint_names)
        if missing:
            raise ConfigError(None, "joint_names", f"skeleton lacks joints {missing} needed by mapping '{self.name}'",
                              "use a motion file from a model with this skeleton or pick another mapping")
        row = {n: i for i, n in enumerate(joint_names)}
        return MappingIndices(
            hips=row[self.hips], spine_upper=row[self.spine_upper], neck=row[self.neck], head=row[self.head],
            left=_arm_indices(self.left, row), right=_arm_indices(self.right, row))


@dataclass(frozen=True)
class ArmIndices:
    shoulder: int
    elbow: int
    wrist: int
    index_knuckle: int | None
    pinky_knuckle: int | None
    knuckles: np.ndarray   # (k,) rows of finger-chain knuckles
    tips: np.ndarray       # (k,) rows of finger-chain tips


@dataclass(frozen=True)
class MappingIndices:
    """A mapping resolved against one skeleton's joint order."""

    hips: int
    spine_upper: int
    neck: int
    head: int
    left: ArmIndices
    right: ArmIndices


def _arm_indices(arm: ArmJoints, row: dict[str, int]) -> ArmIndices:
    return ArmIndices(
        shoulder=row[arm.shoulder], elbow=row[arm.elbow], wrist=row[arm.wrist],
        index_knuckle=row[arm.index_knuckle] if arm.index_knuckle else None,
        pinky_knuckle=row[arm.pinky_knuckle] if arm.pinky_knuckle else None,
        knuckles=np.array([row[k] for k, _ in arm.finger_chains], dtype=np.intp),
        tips=np.array([row[t] for _, t in arm.finger_chains], dtype=np.intp))


def _fingered_arm(side: str) -> ArmJoints:
    """An arm of a BVH skeleton with 3-bone fingers (both shipped skeletons name the knuckle bone
    `<Finger>1` and the last bone `<Finger>3`; Perception Neuron's extra palm bones are unused)."""
    chains = tuple((f"{side}Hand{f}1", f"{side}Hand{f}3") for f in ("Index", "Middle", "Ring", "Pinky"))
    return ArmJoints(shoulder=f"{side}Arm", elbow=f"{side}ForeArm", wrist=f"{side}Hand",
                     index_knuckle=f"{side}HandIndex1", pinky_knuckle=f"{side}HandPinky1", finger_chains=chains)


#: The 46 joint names of the published Trinity model, in its output order (reference README).
TRINITY46_JOINT_NAMES: tuple[str, ...] = (
    "Hips", "Spine", "Spine1", "Spine2", "Spine3", "Neck", "Neck1", "Head",
    *[n for side in ("Right", "Left") for n in (
        f"{side}Shoulder", f"{side}Arm", f"{side}ForeArm", f"{side}Hand",
        *[f"{side}Hand{f}{k}" for f in ("Thumb", "Index", "Middle", "Ring", "Pinky") for k in (1, 2, 3)])],
)

MAPPINGS: dict[str, SkeletonMapping] = {
    "trinity46": SkeletonMapping(
        name="trinity46", hips="Hips", spine_upper="Spine3", neck="Neck", head="Head",
        left=_fingered_arm("Left"), right=_fingered_arm("Right"), joint_names=TRINITY46_JOINT_NAMES),
    "takeuchi64": SkeletonMapping(
        name="takeuchi64", hips="Hips", spine_upper="Spine2", neck="Neck", head="Head",
        left=_fingered_arm("Left"), right=_fingered_arm("Right")),
}


def find_mapping(joint_names: tuple[str, ...] | list[str], name: str | None = None) -> SkeletonMapping:
    """The shipped mapping for a skeleton, bound to its joint order (`SkeletonMapping.bind`).

    By `name`, or else the first shipped mapping whose joints are all present.

    Trinity's skeleton has "Spine3"; Perception Neuron's has "RightInHandIndex" and no "Spine3",
    so the two are told apart by names alone.
    """
    if name is not None:
        if name not in MAPPINGS:
            raise ConfigError(None, "mapping", f"unknown skeleton mapping '{name}'",
                              f"use one of: {', '.join(MAPPINGS)}")
        return MAPPINGS[name].bind(joint_names)
    present = set(joint_names)
    if "RightInHandIndex" in present or "LeftInHandIndex" in present:
        order = ["takeuchi64", "trinity46"]
    else:
        order = ["trinity46", "takeuchi64"]
    for key in order:
        if not MAPPINGS[key].missing(joint_names):
            return MAPPINGS[key].bind(joint_names)
    closest = min(MAPPINGS.values(), key=lambda m: len(m.missing(joint_names)))
    raise ConfigError(None, "joint_names", f"no shipped skeleton mapping fits these {len(joint_names)} joints "
                      f"(closest '{closest.name}' lacks {closest.missing(joint_names)[:6]})",
                      "name the hips, spine, neck, head, arm and finger joints like the Trinity or "
                      "Perception Neuron BVH skeletons")

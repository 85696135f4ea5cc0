"""Which joints of a human skeleton play which part in retargeting, found by joint names.

The model's output is a set of named 3D points. Retargeting only needs a few of them (hips and
upper spine for the torso's up axis, the shoulder joints for its side axis, elbows, wrists,
knuckles, finger tips, neck and head); a `SkeletonMapping` names them, so no code depends on
joint indices. Each skeleton's mapping is a data file, `mappings/NAME.toml` (where its names
come from is written in it): `trinity46` (GENEA 2020 / Trinity, and BEAT, which names its joints
the same way), `takeuchi64` (the paper's Japanese data, Perception Neuron) and `twh` (Talking
With Hands, GENEA 2022 / 2023). A new skeleton is a new file.

Mapping by names (not by skeleton name) lets any skeleton with these names work.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from gesture_robot.errors import ConfigError
from gesture_robot.retarget.neutral import SkeletonNeutral, neutral_from_table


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
    #: The skeleton's world up (unit, skeleton coordinates): the spine's lean is measured from it.
    #: BVH skeletons (every shipped one) are Y up; a file may say `up_axis = "z"`.
    up_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    #: The skeleton's neutral lean, head tilt and head range from a dataset (`neutral.py`); None: its
    #: geometry is read as it is.
    neutral: SkeletonNeutral | None = None
    #: The upper spine joints taken, first present first, where a skeleton lacks `spine_upper` (one
    #: skeleton's exports with and without a bone: `bind` and `indices` settle which).
    spine_upper_fallback: tuple[str, ...] = ()

    def with_neutral(self, neutral: SkeletonNeutral | None) -> "SkeletonMapping":
        """This mapping with another neutral (a dataset's, or None to read the geometry as it is)."""
        return replace(self, neutral=neutral)

    def bind(self, joint_names: tuple[str, ...] | list[str]) -> "SkeletonMapping":
        """This mapping for a skeleton with rows in `joint_names` order (checked: all present), its
        upper spine the one of `spine_upper`, `spine_upper_fallback` that skeleton has."""
        self.indices(joint_names)
        return replace(self._settled(joint_names), joint_names=tuple(joint_names))

    def _settled(self, joint_names: tuple[str, ...] | list[str]) -> "SkeletonMapping":
        """This mapping with `spine_upper` the first of it and its fallbacks in `joint_names` (as it is
        where none is: `missing` names it)."""
        if not self.spine_upper_fallback or self.spine_upper in joint_names:
            return self
        present = [n for n in self.spine_upper_fallback if n in joint_names]
        return replace(self, spine_upper=present[0], spine_upper_fallback=()) if present else self

    def required_names(self) -> tuple[str, ...]:
        """Every joint name this mapping reads."""
        return (self.hips, self.spine_upper, self.neck, self.head, *self.left.names(), *self.right.names())

    def missing(self, joint_names: tuple[str, ...] | list[str]) -> list[str]:
        present = set(joint_names)
        return [n for n in self._settled(joint_names).required_names() if n not in present]

    def indices(self, joint_names: tuple[str, ...] | list[str]) -> "MappingIndices":
        """Resolve names to row indices of a (J, 3) positions array with these `joint_names`."""
        mapping = self._settled(joint_names)
        missing = mapping.missing(joint_names)
        if missing:
            raise ConfigError(
                None,
                "joint_names",
                f"skeleton lacks joints {missing} needed by mapping '{mapping.name}'",
                "use a motion file from a model with this skeleton or pick another mapping",
            )
        row = {n: i for i, n in enumerate(joint_names)}
        return MappingIndices(
            hips=row[mapping.hips],
            spine_upper=row[mapping.spine_upper],
            neck=row[mapping.neck],
            head=row[mapping.head],
            left=_arm_indices(mapping.left, row),
            right=_arm_indices(mapping.right, row),
        )


@dataclass(frozen=True)
class ArmIndices:
    shoulder: int
    elbow: int
    wrist: int
    index_knuckle: int | None
    pinky_knuckle: int | None
    knuckles: np.ndarray  # (k,) rows of finger-chain knuckles
    tips: np.ndarray  # (k,) rows of finger-chain tips

    @property
    def palm(self) -> tuple[int, int] | None:
        """(index knuckle, pinky knuckle) rows, the across-the-palm direction; None without both."""
        if self.index_knuckle is None or self.pinky_knuckle is None:
            return None
        return self.index_knuckle, self.pinky_knuckle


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
        shoulder=row[arm.shoulder],
        elbow=row[arm.elbow],
        wrist=row[arm.wrist],
        index_knuckle=row[arm.index_knuckle] if arm.index_knuckle else None,
        pinky_knuckle=row[arm.pinky_knuckle] if arm.pinky_knuckle else None,
        knuckles=np.array([row[k] for k, _ in arm.finger_chains], dtype=np.intp),
        tips=np.array([row[t] for _, t in arm.finger_chains], dtype=np.intp),
    )


#: One TOML file per skeleton (the mapping as data): gesture_robot/retarget/mappings/NAME.toml.
MAPPINGS_DIR = Path(__file__).resolve().parent / "mappings"
SIDES = ("Left", "Right")


def _arm_from_template(template: dict[str, Any], side: str, path: Path) -> ArmJoints:
    """An arm from the file's [arm] table, "{side}" replaced by that side's name."""

    def named(value: str) -> str:
        return value.replace("{side}", side)

    try:
        chains = tuple((named(knuckle), named(tip)) for knuckle, tip in template.get("finger_chains", ()))
        return ArmJoints(
            shoulder=named(template["shoulder"]),
            elbow=named(template["elbow"]),
            wrist=named(template["wrist"]),
            index_knuckle=named(template["index_knuckle"]) if "index_knuckle" in template else None,
            pinky_knuckle=named(template["pinky_knuckle"]) if "pinky_knuckle" in template else None,
            finger_chains=chains,
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(
            path,
            "arm",
            f"the [arm] table is incomplete or malformed ({exc})",
            "give shoulder, elbow and wrist (and optionally index_knuckle, pinky_knuckle, "
            "finger_chains) with {side} where the side's name goes",
        ) from exc


def _axis(path: Path, name: str) -> tuple[float, float, float]:
    """ "y", "+z", "-x" ... -> a unit vector."""
    sign = -1.0 if name.startswith("-") else 1.0
    letter = name.lstrip("+-").lower()
    if letter not in ("x", "y", "z"):
        raise ConfigError(path, "up_axis", f"'{name}' is not an axis", 'give "x", "y" or "z" (optionally signed)')
    axis = [0.0, 0.0, 0.0]
    axis["xyz".index(letter)] = sign
    return (axis[0], axis[1], axis[2])


def load_mapping_file(path: str | Path) -> tuple[SkeletonMapping, tuple[str, ...]]:
    """A mapping file -> (mapping, joint names whose presence makes it the first one tried)."""
    path = Path(path)
    try:
        values = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(path, None, f"cannot read the skeleton mapping ({exc})", "fix or remove the file") from exc
    for key in ("name", "hips", "spine_upper", "neck", "head", "arm"):
        if key not in values:
            raise ConfigError(path, key, "missing", "a mapping names hips, spine_upper, neck, head and an [arm] table")
    side_names = {side: str(values.get("side_names", {}).get(side, side)) for side in SIDES}
    order = values.get("joint_order")
    up = _axis(path, str(values.get("up_axis", "y")))
    neutral = neutral_from_table(values["neutral"], path) if "neutral" in values else None
    fallback = values.get("spine_upper_fallback", [])
    if not isinstance(fallback, list) or not all(isinstance(n, str) for n in fallback):
        raise ConfigError(
            path, "spine_upper_fallback", f"{fallback!r} is not a list of joint names", 'give e.g. ["Spine1"]'
        )
    mapping = SkeletonMapping(
        name=str(values["name"]),
        hips=str(values["hips"]),
        spine_upper=str(values["spine_upper"]),
        neck=str(values["neck"]),
        head=str(values["head"]),
        left=_arm_from_template(values["arm"], side_names["Left"], path),
        right=_arm_from_template(values["arm"], side_names["Right"], path),
        joint_names=tuple(str(n) for n in order) if order else None,
        up_axis=up,
        neutral=neutral,
        spine_upper_fallback=tuple(fallback),
    )
    return mapping, tuple(str(n) for n in values.get("prefer_when_present", ()))


def _shipped_mappings() -> tuple[dict[str, SkeletonMapping], dict[str, tuple[str, ...]]]:
    mappings, preferences = {}, {}
    for path in sorted(MAPPINGS_DIR.glob("*.toml")):
        mapping, prefer = load_mapping_file(path)
        mappings[mapping.name], preferences[mapping.name] = mapping, prefer
    return mappings, preferences


MAPPINGS, _PREFER_WHEN_PRESENT = _shipped_mappings()
#: The 46 joint names of the published Trinity model, in its output order (mappings/trinity46.toml).
TRINITY46_JOINT_NAMES: tuple[str, ...] = MAPPINGS["trinity46"].joint_names or ()


def find_mapping(joint_names: tuple[str, ...] | list[str], name: str | None = None) -> SkeletonMapping:
    """The shipped mapping for a skeleton, bound to its joint order (`SkeletonMapping.bind`).

    By `name`, or else the first shipped mapping whose joints are all present.

    Trinity's skeleton has "Spine3"; Perception Neuron's has "RightInHandIndex" and no "Spine3";
    Talking With Hands names its bones "b_...": skeletons are told apart by names alone.
    """
    if name is not None:
        if name not in MAPPINGS:
            raise ConfigError(
                None, "mapping", f"unknown skeleton mapping '{name}'", f"use one of: {', '.join(MAPPINGS)}"
            )
        return MAPPINGS[name].bind(joint_names)
    present = set(joint_names)

    # First the mappings whose telltale joints are present (Perception Neuron's palm bones, ...),
    # then those without telltales (trinity46), then the rest.
    def rank(key: str) -> int:
        telltales = _PREFER_WHEN_PRESENT[key]
        return 0 if any(n in present for n in telltales) else 1 if not telltales else 2

    order = sorted(MAPPINGS, key=rank)
    for key in order:
        if not MAPPINGS[key].missing(joint_names):
            return MAPPINGS[key].bind(joint_names)
    closest = min(MAPPINGS.values(), key=lambda m: len(m.missing(joint_names)))
    raise ConfigError(
        None,
        "joint_names",
        f"no shipped skeleton mapping fits these {len(joint_names)} joints "
        f"(closest '{closest.name}' lacks {closest.missing(joint_names)[:6]})",
        f"add a mapping file for this skeleton to {MAPPINGS_DIR} (see the shipped ones)",
    )

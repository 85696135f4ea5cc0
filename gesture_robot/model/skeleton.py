"""The frame a model's joint positions are expressed in: joint names, units and axes (no torch)."""

from __future__ import annotations

from dataclasses import dataclass

from gesture_robot.model.json_record import JsonRecord

SIGNED_AXES = ("+x", "-x", "+y", "-y", "+z", "-z")


@dataclass(frozen=True)
class Skeleton(JsonRecord):
    """The frame the positions are expressed in.

    `joint_names` in output order; `units` of the coordinates ("cm"); `up_axis` and `facing`
    as signed axes ("+y", "-z": the speaker stands along +Y and looks towards -Z).
    """

    name: str
    joint_names: tuple[str, ...]
    units: str = "cm"
    up_axis: str = "+y"
    facing: str = "-z"

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(str(name) for name in self.joint_names))
        if not self.joint_names or len(set(self.joint_names)) != len(self.joint_names):
            raise ValueError(f"skeleton '{self.name}' needs unique joint names, got {len(self.joint_names)}")
        for label, axis in (("up_axis", self.up_axis), ("facing", self.facing)):
            if axis not in SIGNED_AXES:
                raise ValueError(f"skeleton {label} must be one of {SIGNED_AXES}, not {axis!r}")
        if self.up_axis[1] == self.facing[1]:
            raise ValueError(f"skeleton up axis {self.up_axis} and facing {self.facing} must differ")

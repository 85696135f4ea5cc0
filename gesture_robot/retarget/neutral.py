"""A skeleton's neutral pose and head range, from a dataset's own motion: what the robot's rest means.

A skeleton's geometry is not a robot's zero: the Trinity speaker's neck -> head line leans ~15 deg
forward when the speaker looks ahead, a Talking With Hands skeleton's hips -> upper spine line is
not its world's vertical, and read as they are, a head looking ahead tilts the robot's head onto
its limit and arms hanging down swing forward. So each skeleton mapping carries its neutral, from
a dataset's statistics: the training data's, which `gesture-robot train` stores in the checkpoint
(`PROVENANCE_KEY`); `[neutral]` in `mappings/NAME.toml` (written by `tools/skeleton_neutral.py` from a
dataset's motion); or the training data's mean pose, which every checkpoint stores (lean and tilt only).
One format for all (`SkeletonNeutral.as_table`, read back by `neutral_from_table`):

- `spine_lean_rad` (forward, sideways): the median lean of hips -> upper spine from the world's
  up; the speaker's torso frame is turned back by it, so a speaker standing as usual is upright;
- `head_tilt_rad` (forward, sideways): the median neck -> head tilt in that torso frame; the head's
  tilts are read from it, so the usual head maps onto the robot's rest;
- `head_spread_rad` (forward, sideways): the 98th percentile of |tilt - neutral|: the retargeter
  scales a head joint down where the robot file's gain would carry that spread past the joint's
  soft knee (`Retargeter`), so real motion stays off the head's limits;
- `limbs` (`[neutral.limbs]`): each limb direction the solve matches (the spine, and per arm the
  upper arm in the torso frame and the forearm in the upper arm's), its usual direction (the
  median) and, towards each of `BEARINGS` bearings around it, how far its swing from there goes
  (the 98th percentile over the frames that swing that way; `LimbSpread`):
  `limb_range.LimbRanges` solves those extremes on the robot and scales a limb's swing where they
  would carry a joint of its chain a margin into its soft knee (`limb_range.KNEE_DEPTH`).

`HumanPoseReader` applies the two rotations; `neutral_fit.neutral_from_motion` computes the figures.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gesture_robot.errors import ConfigError

#: The limb directions a `[neutral.limbs]` table may give (`LimbSpread.limb`).
LIMBS = ("spine", "left_upper", "left_fore", "right_upper", "right_fore")
#: Bearings around a limb's usual direction at which its swing's reach is given (every 45 deg, from
#: the first of `swing_axes`, towards the second).
BEARINGS = 8
#: The checkpoint provenance key under which `gesture-robot train` stores the training data's neutral
#: (`SkeletonNeutral.as_table`: the `[neutral]` table's keys, full precision).
PROVENANCE_KEY = "skeleton_neutral"
#: The fix a bad table's error gives: a mapping file's, a checkpoint's.
TABLE_FIX = "rewrite the table with tools/skeleton_neutral.py"
CHECKPOINT_FIX = (
    f"train the model again (`gesture-robot train` stores its data's neutral), or delete '{PROVENANCE_KEY}' "
    "from its provenance to use the skeleton mapping's"
)


@dataclass(frozen=True)
class LimbSpread:
    """One limb direction's usual direction and how far its swing goes each way, from a dataset.

    `direction`: unit, the spine's in the lean frame, an upper arm's in the torso frame, a forearm's
    in its upper arm's frame (the upper arm's swing from its own usual direction taken back, so a
    bend of the elbow is the same figure wherever the arm points). `reach_rad` (`BEARINGS`,): per
    bearing b (b x 45 deg along `swing_axes(direction)`) the 98th percentile of the swing's size
    (rad) over the frames whose swing points within half a bearing's step of it; 0 where none does.
    Per bearing, not per axis: a limb that swings along a diagonal (up and out) is far out on both
    axes at once, which percentiles per axis put outside their ellipse in most of those frames."""

    limb: str
    direction: tuple[float, float, float]
    reach_rad: tuple[float, ...]


@dataclass(frozen=True)
class SkeletonNeutral:
    """A skeleton's neutral (rad, forward then sideways) and where the figures come from."""

    spine_lean_rad: tuple[float, float]
    head_tilt_rad: tuple[float, float]
    head_spread_rad: tuple[float, float] | None
    source: str
    limbs: tuple[LimbSpread, ...] = ()

    def torso_correction(self) -> np.ndarray:
        """(3, 3) turning torso-frame directions so the neutral torso is upright (C: e_z -> the lean)."""
        return rotation_from_z(tilted_z(self.spine_lean_rad))

    def head_correction(self) -> np.ndarray:
        """(3, 3) turning head directions so the neutral head points straight up (H: the tilt -> e_z)."""
        return rotation_from_z(tilted_z(self.head_tilt_rad)).T

    def as_table(self) -> dict[str, Any]:
        """The `[neutral]` table as plain data (lists, floats at full precision, text): what a checkpoint
        stores (`PROVENANCE_KEY`, JSON) and `neutral_from_table` reads back."""
        table: dict[str, Any] = {"spine_lean_rad": list(self.spine_lean_rad), "head_tilt_rad": list(self.head_tilt_rad)}
        if self.head_spread_rad is not None:
            table["head_spread_rad"] = list(self.head_spread_rad)
        table["source"] = self.source
        if self.limbs:
            limbs = {s.limb: {"direction": list(s.direction), "reach_rad": list(s.reach_rad)} for s in self.limbs}
            table["limbs"] = limbs
        return table

    def toml_table(self) -> str:
        """The `[neutral]` table of a mapping file."""
        lines = [
            "[neutral]",
            f"spine_lean_rad = [{self.spine_lean_rad[0]:.4f}, {self.spine_lean_rad[1]:.4f}]",
            f"head_tilt_rad = [{self.head_tilt_rad[0]:.4f}, {self.head_tilt_rad[1]:.4f}]",
        ]
        if self.head_spread_rad is not None:
            lines.append(f"head_spread_rad = [{self.head_spread_rad[0]:.4f}, {self.head_spread_rad[1]:.4f}]")
        lines.append(f"source = {json.dumps(self.source)}")
        if self.limbs:
            lines += ["", "[neutral.limbs]"]
            for spread in self.limbs:
                direction = ", ".join(f"{v:.4f}" for v in spread.direction)
                reach = ", ".join(f"{r:.4f}" for r in spread.reach_rad)
                lines.append(f"{spread.limb} = {{ direction = [{direction}], reach_rad = [{reach}] }}")
        return "\n".join(lines) + "\n"


def neutral_from_table(
    table: Any, path: str | Path | None, key: str = "neutral", fix: str = TABLE_FIX
) -> SkeletonNeutral:
    """A neutral from its table (a mapping file's `[neutral]`, as TOML reads it, or a checkpoint's
    `PROVENANCE_KEY`, as JSON reads it): the one reader of the format. A bad one is a `ConfigError`
    naming `path` and the key under `key`, with `fix`."""
    if not isinstance(table, Mapping) or not isinstance(table.get("source"), str):
        raise ConfigError(path, key, "needs spine_lean_rad, head_tilt_rad and a source (text)", fix)
    for name in ("spine_lean_rad", "head_tilt_rad"):
        if name not in table:
            raise ConfigError(path, f"{key}.{name}", "missing", fix)
    spread = (
        _pair(path, f"{key}.head_spread_rad", table["head_spread_rad"], fix) if "head_spread_rad" in table else None
    )
    return SkeletonNeutral(
        _pair(path, f"{key}.spine_lean_rad", table["spine_lean_rad"], fix),
        _pair(path, f"{key}.head_tilt_rad", table["head_tilt_rad"], fix),
        spread,
        table["source"],
        _limbs(path, f"{key}.limbs", table["limbs"], fix) if "limbs" in table else (),
    )


def stored_neutral(provenance: Mapping[str, Any]) -> Any:
    """The neutral table a checkpoint's provenance stores (`PROVENANCE_KEY`), as stored (None: an older
    or imported model, none); `neutral_from_table(..., key=PROVENANCE_KEY, fix=CHECKPOINT_FIX)` reads it."""
    return provenance.get(PROVENANCE_KEY)


def _numbers(value: Any, count: int) -> bool:
    return (
        isinstance(value, list)
        and len(value) == count
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )


def _pair(path: str | Path | None, key: str, value: Any, fix: str) -> tuple[float, float]:
    if not _numbers(value, 2):
        raise ConfigError(path, key, f"{value!r} is not two numbers", f"give [forward, sideways] in rad, or {fix}")
    return (float(value[0]), float(value[1]))


def _limbs(path: str | Path | None, key: str, table: Any, fix: str) -> tuple[LimbSpread, ...]:
    """The limbs table: per limb direction its usual direction and its reach per bearing."""
    if not isinstance(table, Mapping):
        raise ConfigError(path, key, "is not a table", fix)
    found = [_limb(path, f"{key}.{limb}", limb, entry, fix) for limb, entry in table.items()]
    # In `LIMBS` order, whatever order the table gives (a checkpoint's JSON keeps its keys sorted).
    found.sort(key=lambda spread: LIMBS.index(spread.limb))
    for side in ("left", "right"):
        if f"{side}_fore" in table and f"{side}_upper" not in table:
            # A forearm's direction is given in its upper arm's usual frame: without it, it means nothing.
            raise ConfigError(path, f"{key}.{side}_fore", f"needs {side}_upper beside it", fix)
    return tuple(found)


def _limb(path: str | Path | None, key: str, limb: str, entry: Any, fix: str) -> LimbSpread:
    if limb not in LIMBS:
        raise ConfigError(path, key, "is not a limb direction", f"use {', '.join(LIMBS)}")
    if not isinstance(entry, Mapping) or set(entry) != {"direction", "reach_rad"}:
        raise ConfigError(path, key, f"needs direction = [x, y, z] and reach_rad = [{BEARINGS} numbers], only", fix)
    if not _numbers(entry["direction"], 3) or not all(math.isfinite(v) for v in entry["direction"]):
        raise ConfigError(path, f"{key}.direction", f"{entry['direction']!r} is not three numbers", fix)
    direction = np.array(entry["direction"], dtype=np.float64)
    length = float(np.linalg.norm(direction))
    if not length > 1e-9:
        raise ConfigError(path, f"{key}.direction", "has no length", fix)
    reach = entry["reach_rad"]
    if not _numbers(reach, BEARINGS) or not all(0.0 <= v <= math.pi for v in reach):
        raise ConfigError(path, f"{key}.reach_rad", f"{reach!r} is not {BEARINGS} angles in 0..pi", fix)
    # A unit direction (a checkpoint's, stored at full precision) is kept bit for bit: it reads back equal.
    unit = direction if abs(length - 1.0) < 1e-12 else direction / length
    return LimbSpread(limb, (float(unit[0]), float(unit[1]), float(unit[2])), tuple(float(v) for v in reach))


def tilted_z(tilt_rad: tuple[float, float]) -> np.ndarray:
    """(3,) the unit up vector tilted forward and sideways by these angles (atan2 of x and y over z)."""
    v = np.array([math.tan(tilt_rad[0]), math.tan(tilt_rad[1]), 1.0])
    return v / np.linalg.norm(v)


def rotation_from_z(v: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation taking (0, 0, 1) onto the unit vector `v` (Rodrigues)."""
    axis = np.array([-v[1], v[0], 0.0])
    sin = float(np.linalg.norm(axis))
    cos = float(v[2])
    if sin < 1e-12:
        return np.eye(3)
    k = axis / sin
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sin * skew + (1.0 - cos) * skew @ skew


def tilts(directions: np.ndarray) -> np.ndarray:
    """(T, 2) forward and sideways tilts of (T, 3) directions (x forward, y left, z up)."""
    return np.stack([np.arctan2(directions[:, 0], directions[:, 2]), np.arctan2(directions[:, 1], directions[:, 2])], 1)


def swing_axes(direction: np.ndarray) -> np.ndarray:
    """(2, 3) two unit axes across the unit `direction`: forward (x) made perpendicular to it (up, z,
    where it points forward), and their cross product; a limb's swing is measured along them."""
    n = np.asarray(direction, dtype=np.float64)
    first = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    first = first - (first @ n) * n
    first /= np.linalg.norm(first)
    return np.stack([first, np.cross(n, first)])


def swing_from(direction: np.ndarray, units: np.ndarray) -> np.ndarray:
    """(T, 2) the swing of unit vectors `units` (T, 3) from `direction`, along `swing_axes` (rad):
    the turn's angle times its unit tangent at `direction` (the logarithm on the sphere)."""
    n = np.asarray(direction, dtype=np.float64)
    units = np.asarray(units, dtype=np.float64).reshape(-1, 3)
    cos = units @ n
    across = units - cos[:, None] * n
    sin = np.linalg.norm(across, axis=1)
    angle = np.arctan2(sin, cos)
    tangent = across * (angle / np.where(sin > 1e-12, sin, 1.0))[:, None]
    return tangent @ swing_axes(n).T


def swung(direction: np.ndarray, swing_rad: np.ndarray) -> np.ndarray:
    """(T, 3) `direction` swung by (T, 2) swings along `swing_axes` (the inverse of `swing_from`)."""
    n = np.asarray(direction, dtype=np.float64)
    tangent = np.asarray(swing_rad, dtype=np.float64).reshape(-1, 2) @ swing_axes(n)
    angle = np.linalg.norm(tangent, axis=1)
    along = tangent / np.where(angle > 1e-12, angle, 1.0)[:, None]
    return np.cos(angle)[:, None] * n + np.sin(angle)[:, None] * along


def rotations_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) the smallest rotations taking unit `a` (3,) onto unit vectors `b` (T, 3) (Rodrigues;
    a half turn about an axis across `a` where b is opposite)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
    axis = np.cross(a, b)
    cos = b @ a
    skew = np.zeros((b.shape[0], 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    skew -= skew.transpose(0, 2, 1)
    opposite = cos < -1.0 + 1e-9
    factor = 1.0 / np.where(opposite, 1.0, 1.0 + cos)
    out = np.eye(3) + skew + (skew @ skew) * factor[:, None, None]
    if opposite.any():
        k = swing_axes(a)[0]
        out[opposite] = 2.0 * np.outer(k, k) - np.eye(3)
    return out

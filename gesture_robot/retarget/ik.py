"""Analytic inverse kinematics: human joint positions -> the 14 NAO-like angles (raw, no limits).

Everything is computed from segment directions in the torso frame, so the result does not depend
on the skeleton's units, body size, position or the direction it faces. The torso frame is built
from the spine (hips -> upper spine = up) and the two shoulder joints (right -> left = left),
and follows NAO: x forward, y left, z up. Conventions are those of `nao_kinematics`, whose
forward kinematics this inverts exactly.

Singular and degenerate cases keep the previous value of the affected angles instead of
flipping: a straight elbow (elbow yaw undefined), an upper arm along the shoulder axis (shoulder
pitch undefined; outside NAO's shoulder-roll range anyway), a hand seen edge-on along the
forearm (wrist yaw undefined), a head segment not above the neck, and zero-length segments.
"""

from __future__ import annotations

import math

import numpy as np

from gesture_robot.retarget.mapping import ArmIndices, MappingIndices
from gesture_robot.retarget.nao_kinematics import ANGLE_INDEX, HAND_CLOSED_CURL_RAD, NAO_ANGLE_NAMES

#: Below this elbow flexion (rad) the elbow counts as straight and ElbowYaw is held. NAO's own
#: ElbowRoll never goes below 0.0349 rad, so every pose the robot can take stays solvable.
STRAIGHT_ELBOW_RAD = 0.02
#: Below this cos(ShoulderRoll) (~ arm within 0.06 rad of the shoulder axis) ShoulderPitch is held.
ARM_ALONG_AXIS_COS = 0.06
#: Relative length under which a direction counts as undefined.
_TINY = 1e-9

_ARM_PARTS = ("ShoulderPitch", "ShoulderRoll", "ElbowYaw", "ElbowRoll", "WristYaw", "Hand")
_ARM_COLUMNS = {side: {part: ANGLE_INDEX[side + part] for part in _ARM_PARTS} for side in ("L", "R")}


def torso_rotation(positions: np.ndarray, idx: MappingIndices) -> np.ndarray | None:
    """World-to-torso rotation (3, 3) (rows: forward, left, up), or None when degenerate."""
    up = (positions[idx.spine_upper] - positions[idx.hips]).tolist()
    side = (positions[idx.left.shoulder] - positions[idx.right.shoulder]).tolist()
    up_len = _norm(up)
    if not up_len > _TINY:
        return None
    up = [c / up_len for c in up]
    along = side[0] * up[0] + side[1] * up[1] + side[2] * up[2]
    left = [side[k] - along * up[k] for k in range(3)]
    left_len = _norm(left)
    if not left_len > _TINY * max(1.0, _norm(side)):
        return None
    left = [c / left_len for c in left]
    forward = [left[1] * up[2] - left[2] * up[1], left[2] * up[0] - left[0] * up[2], left[0] * up[1] - left[1] * up[0]]
    return np.array([forward, left, up])


def _upper_arm_local(v: list[float], pitch: float, roll: float) -> tuple[float, float, float]:
    """(Ry(pitch) Rz(roll))^T v, written out: torso-frame vector -> upper-arm frame."""
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    return (cp * cr * v[0] + sr * v[1] - sp * cr * v[2],
            -cp * sr * v[0] + cr * v[1] + sp * sr * v[2],
            sp * v[0] + cp * v[2])


def _forearm_local(g: tuple[float, float, float], yaw: float, roll: float) -> tuple[float, float, float]:
    """(Rx(yaw) Rz(roll))^T g, written out: upper-arm-frame vector -> forearm frame."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cr, sr = math.cos(roll), math.sin(roll)
    return (cr * g[0] + cy * sr * g[1] + sy * sr * g[2],
            -sr * g[0] + cy * cr * g[1] + sy * cr * g[2],
            -sy * g[1] + cy * g[2])


def _norm(v: list[float] | tuple[float, float, float]) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


class NaoIK:
    """Stateful analytic IK for one skeleton; `solve(positions)` -> (14,) raw angles in rad.

    Angles are in `NAO_ANGLE_NAMES` order (the hand entries are openness 0..1, unbounded here).
    The state is the previous result, used wherever the pose leaves an angle undefined; it
    starts at `initial_angles` (e.g. the robot's rest pose). Runs per frame in the control
    loop, so the per-arm algebra is written out on floats and the vector work is one gather.
    """

    def __init__(self, indices: MappingIndices, initial_angles: np.ndarray):
        self.indices = indices
        self.previous = np.asarray(initial_angles, dtype=np.float64).copy()
        self._torso = np.eye(3)
        self.held_angles = 0  # how many angle values were held in singular cases (diagnostics)
        self.last_frame_finite = True
        # Segments read in the torso frame, one gather per frame: the head, then per arm the
        # upper arm, the forearm and the hand's across-the-palm direction (index -> pinky).
        pairs = [(indices.neck, indices.head)]
        for arm in (indices.left, indices.right):
            across = (arm.index_knuckle, arm.pinky_knuckle) if arm.index_knuckle is not None else (arm.wrist, arm.wrist)
            pairs += [(arm.shoulder, arm.elbow), (arm.elbow, arm.wrist), across]
        self._tails = np.array([t for t, _ in pairs], dtype=np.intp)
        self._heads = np.array([h for _, h in pairs], dtype=np.intp)
        self._init_hand_tables(indices)

    def _init_hand_tables(self, indices: MappingIndices) -> None:
        hands = [(arm, side) for arm, side in ((indices.left, "L"), (indices.right, "R")) if arm.knuckles.size]
        self._hand_columns = np.array([ANGLE_INDEX[side + "Hand"] for _, side in hands], dtype=np.intp)
        self._wrist_rows = np.array([arm.wrist for arm, _ in hands], dtype=np.intp)
        self._knuckle_rows = np.concatenate([arm.knuckles for arm, _ in hands] or [np.zeros(0, np.intp)])
        self._tip_rows = np.concatenate([arm.tips for arm, _ in hands] or [np.zeros(0, np.intp)])
        self._finger_hand = np.concatenate([np.full(arm.knuckles.size, h, np.intp) for h, (arm, _) in enumerate(hands)]
                                           or [np.zeros(0, np.intp)])
        # (hands, n) averaging matrix: row h averages the fingers of hand h.
        self._hand_mean = np.zeros((len(hands), self._finger_hand.size))
        for h in range(len(hands)):
            mask = self._finger_hand == h
            self._hand_mean[h, mask] = 1.0 / mask.sum()

    def solve(self, positions: np.ndarray) -> np.ndarray:
        """(J, 3) joint positions in any units and frame -> (14,) angles; non-finite input holds all."""
        angles = self.previous.copy()
        self.last_frame_finite = bool(np.isfinite(positions).all())
        if not self.last_frame_finite:
            self.held_angles += angles.size
            return angles
        torso = torso_rotation(positions, self.indices)
        if torso is None:
            self.held_angles += 1
            torso = self._torso
        self._torso = torso
        segments = ((positions[self._heads] - positions[self._tails]) @ torso.T).tolist()
        out = angles.tolist()
        self._solve_head(segments[0], out)
        self._solve_arm(segments[1:4], self.indices.left.index_knuckle is not None, "L", out)
        self._solve_arm(segments[4:7], self.indices.right.index_knuckle is not None, "R", out)
        angles[:] = out
        self._solve_hands(positions, angles)
        self.previous = angles
        return angles.copy()

    def _solve_head(self, d: list[float], out: list[float]) -> None:
        norm = _norm(d)
        if not norm > _TINY or d[2] <= 0.05 * norm:
            self.held_angles += 2
            return
        out[ANGLE_INDEX["HeadPitch"]] = math.atan2(d[0], d[2])
        out[ANGLE_INDEX["HeadYaw"]] = math.atan2(d[1], d[2])

    def _solve_arm(self, segments: list[list[float]], has_knuckles: bool, side: str, out: list[float]) -> None:
        upper, fore, across = segments
        upper_len, fore_len = _norm(upper), _norm(fore)
        if not (upper_len > _TINY and fore_len > _TINY):
            self.held_angles += 6
            return
        col = _ARM_COLUMNS[side]
        roll = math.asin(max(-1.0, min(1.0, upper[1] / upper_len)))
        if math.hypot(upper[0], upper[2]) > ARM_ALONG_AXIS_COS * upper_len:
            out[col["ShoulderPitch"]] = math.atan2(-upper[2], upper[0])
        else:
            self.held_angles += 1
        out[col["ShoulderRoll"]] = roll
        pitch = out[col["ShoulderPitch"]]
        fore_local = _upper_arm_local(fore, pitch, roll)
        flexion = math.acos(max(-1.0, min(1.0, fore_local[0] / fore_len)))
        # NAO's ranges fix the sign of ElbowRoll (left <= 0, right >= 0), which makes ElbowYaw unique.
        mirror = 1.0 if side == "L" else -1.0
        out[col["ElbowRoll"]] = -mirror * flexion
        if flexion > STRAIGHT_ELBOW_RAD:
            out[col["ElbowYaw"]] = math.atan2(-mirror * fore_local[2], -mirror * fore_local[1])
        else:
            self.held_angles += 1
        if not has_knuckles:
            return
        hand = _forearm_local(_upper_arm_local(across, pitch, roll), out[col["ElbowYaw"]], out[col["ElbowRoll"]])
        across_len = _norm(hand)
        if across_len > _TINY and math.hypot(hand[1], hand[2]) > 0.1 * across_len:
            out[col["WristYaw"]] = math.atan2(hand[1], -hand[2])
        else:
            self.held_angles += 1

    def _solve_hands(self, positions: np.ndarray, angles: np.ndarray) -> None:
        """Openness from the mean finger curl of each hand (angles between vectors: frame-free)."""
        if self._finger_hand.size == 0:
            return
        knuckles = positions[self._knuckle_rows]                                    # (n, 3)
        axes = self._hand_mean @ knuckles - positions[self._wrist_rows]             # (hands, 3)
        fingers = positions[self._tip_rows] - knuckles                              # (n, 3)
        finger_axes = axes[self._finger_hand]                                       # (n, 3)
        norms = np.sqrt((fingers * fingers).sum(axis=1) * (finger_axes * finger_axes).sum(axis=1))
        if not (norms > _TINY).all():
            self.held_angles += 1
            return
        curl = np.arccos(np.clip((fingers * finger_axes).sum(axis=1) / norms, -1.0, 1.0))
        angles[self._hand_columns] = 1.0 - (self._hand_mean @ curl) / HAND_CLOSED_CURL_RAD


__all__ = ["NaoIK", "torso_rotation", "NAO_ANGLE_NAMES", "STRAIGHT_ELBOW_RAD", "ARM_ALONG_AXIS_COS"]

"""Euler angles to rotation matrices, vectorised over frames, in the BVH convention.

A BVH joint with channels `Zrotation Xrotation Yrotation` has the local rotation
`R = Rz(z) @ Rx(x) @ Ry(y)` acting on column vectors: rotations are intrinsic and applied in the
order the channels are listed (Biovision BVH format; the same convention Blender, MotionBuilder
and bvhio use). Any order of the three axes is allowed, and a joint may list fewer than three.
"""

from __future__ import annotations

import numpy as np


def axis_rotation_matrices(axis: str, angles_rad: np.ndarray) -> np.ndarray:
    """Rotations about one coordinate axis.

    axis: "X", "Y" or "Z". angles_rad: (N,) radians. Returns (N, 3, 3) float64 matrices that
    rotate column vectors counter-clockwise (right-handed) about that axis.
    """
    angles = np.asarray(angles_rad, dtype=np.float64)
    cos, sin = np.cos(angles), np.sin(angles)
    matrices = np.zeros(angles.shape + (3, 3), dtype=np.float64)
    i, j = {"X": (1, 2), "Y": (2, 0), "Z": (0, 1)}[axis.upper()]
    k = 3 - i - j
    matrices[..., k, k] = 1.0
    matrices[..., i, i] = cos
    matrices[..., j, j] = cos
    matrices[..., i, j] = -sin
    matrices[..., j, i] = sin
    return matrices


def euler_to_matrices(angles_deg: np.ndarray, axes: str) -> np.ndarray:
    """Compose intrinsic rotations in the listed order.

    angles_deg: (N, len(axes)) degrees, column c about axis `axes[c]`; axes e.g. "ZXY".
    Returns (N, 3, 3) float64: `R = R_axes[0] @ R_axes[1] @ ...`. With no axes, identities.
    """
    angles = np.radians(np.asarray(angles_deg, dtype=np.float64))
    if not axes:
        return np.broadcast_to(np.eye(3), (angles.shape[0], 3, 3)).copy()
    result = axis_rotation_matrices(axes[0], angles[:, 0])
    for column in range(1, len(axes)):
        result = result @ axis_rotation_matrices(axes[column], angles[:, column])
    return result

"""Motion features as in the paper: joint positions plus their first derivatives, standardised.

Kucherenko et al. (IVA 2019, Sec. 3.2): "64 joints -> 384 dims": 3 position + 3 velocity values
per joint. Each dimension is then shifted to mean 0 and scaled to a maximum absolute value of 1
over the training data. `MotionNormalizer` holds those statistics; `to_dict()` / `from_dict()`
carry them inside a checkpoint so that a model always decodes with the statistics it was
trained with.

Layout of a feature row (T, J * 6): `[x0 y0 z0 x1 y1 z1 ... | vx0 vy0 vz0 vx1 ...]`: the J * 3
positions first (joint order of the skeleton), then the J * 3 velocities in the same order.
Velocities are in position units per second (central differences inside, one-sided at the ends).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from gesture_robot.errors import CheckpointError

#: Bumped when the dictionary layout of `MotionNormalizer.to_dict()` changes.
NORMALIZER_FORMAT = 1


def motion_velocities(positions: np.ndarray, fps: float) -> np.ndarray:
    """(T, J, 3) -> (T, J, 3) first derivative in units per second (np.gradient: second-order
    central differences inside, first-order at the ends). A single frame has zero velocity."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.shape[0] < 2:
        return np.zeros_like(positions)
    return np.gradient(positions, 1.0 / fps, axis=0)


def motion_features(positions: np.ndarray, fps: float) -> np.ndarray:
    """(T, J, 3) joint positions at `fps` -> (T, J * 6) float64: positions, then velocities."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3:
        raise ValueError(f"positions must have shape (frames, joints, 3), got {positions.shape}")
    n_frames = positions.shape[0]
    velocities = motion_velocities(positions, fps)
    return np.concatenate([positions.reshape(n_frames, -1), velocities.reshape(n_frames, -1)], axis=1)


def positions_from_features(features: np.ndarray, n_joints: int) -> np.ndarray:
    """(T, >= J * 3) feature rows -> (T, J, 3) positions (the first J * 3 columns)."""
    features = np.asarray(features)
    return features[:, : n_joints * 3].reshape(features.shape[0], n_joints, 3)


def _same_float(reference: np.ndarray, values: np.ndarray) -> np.ndarray:
    return values.astype(np.float32) if np.asarray(reference).dtype == np.float32 else values


@dataclass
class MotionNormalizer:
    """Per-dimension `(x - mean) / max_abs`, so that training data spans [-1, 1] in every dim.

    mean, max_abs: (D,) float64. Dimensions that never move (e.g. a root pinned at the origin)
    get max_abs 1 so that they normalise to 0 instead of dividing by zero.
    """

    mean: np.ndarray
    max_abs: np.ndarray

    @classmethod
    def fit(cls, sequences: Iterable[np.ndarray]) -> "MotionNormalizer":
        """Statistics over all frames of all sequences, each (T, D) (frames weigh equally)."""
        arrays = [np.asarray(s, dtype=np.float64) for s in sequences]
        if not arrays or sum(a.shape[0] for a in arrays) == 0:
            raise ValueError("cannot fit motion statistics to no frames")
        dims = {a.shape[1] for a in arrays if a.ndim == 2}
        if len(dims) != 1 or any(a.ndim != 2 for a in arrays):
            raise ValueError(f"every sequence must be (frames, D) with the same D, got {[a.shape for a in arrays]}")
        total = sum(a.sum(axis=0) for a in arrays)
        mean = total / sum(a.shape[0] for a in arrays)
        max_abs = np.max([np.abs(a - mean).max(axis=0) for a in arrays if len(a)], axis=0)
        # 1e-8 of the largest range counts as "never moves"; such dims are kept at scale 1.
        still = max_abs <= 1e-8 * max(float(max_abs.max()), 1e-300)
        return cls(mean=mean, max_abs=np.where(still, 1.0, max_abs))

    @property
    def dims(self) -> int:
        return int(self.mean.shape[0])

    def normalize(self, features: np.ndarray) -> np.ndarray:
        """(..., D) -> (..., D); float32 in gives float32 out, anything else float64."""
        return _same_float(features, (np.asarray(features, dtype=np.float64) - self.mean) / self.max_abs)

    def denormalize(self, normalized: np.ndarray) -> np.ndarray:
        """Inverse of `normalize`: (..., D) -> (..., D)."""
        return _same_float(normalized, np.asarray(normalized, dtype=np.float64) * self.max_abs + self.mean)

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and ints, safe for JSON, torch.save or a TOML-free checkpoint header."""
        return {"format": NORMALIZER_FORMAT, "mean": self.mean.tolist(), "max_abs": self.max_abs.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "MotionNormalizer":
        """Rebuild from `to_dict()`; a CheckpointError for a missing, mismatched or newer layout."""
        if not isinstance(data, dict) or "mean" not in data or "max_abs" not in data:
            raise CheckpointError("motion statistics are missing 'mean' or 'max_abs'; the checkpoint is "
                                  "corrupt or was not written by gesture-robot")
        if int(data.get("format", 1)) > NORMALIZER_FORMAT:
            raise CheckpointError(f"motion statistics format {data.get('format')} is newer than this "
                                  f"gesture-robot reads ({NORMALIZER_FORMAT}); upgrade gesture-robot")
        mean = np.asarray(data["mean"], dtype=np.float64)
        max_abs = np.asarray(data["max_abs"], dtype=np.float64)
        if mean.ndim != 1 or mean.shape != max_abs.shape:
            raise CheckpointError(f"motion statistics have shapes mean {mean.shape}, max_abs {max_abs.shape}; "
                                  "they must be equal 1-D vectors")
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(max_abs)) and np.all(max_abs > 0)):
            raise CheckpointError("motion statistics hold non-finite or non-positive scales; the checkpoint is corrupt")
        return cls(mean=mean, max_abs=max_abs)

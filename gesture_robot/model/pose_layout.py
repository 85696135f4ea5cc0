"""Where positions sit in a row of motion values (numpy only, so the torch-free streamer can use it).

The paper's motion features are 6 values per joint (Kucherenko et al., IVA 2019, Sec. 3.2: 64
joints -> 384), in the authors' layout `[x0 y0 z0 vx0 vy0 vz0 x1 ...]`: their
`helpers/remove_velocity.py` takes the positions back as the first 3 of every 6 columns.
"""

from __future__ import annotations

import numpy as np


def interleave_velocities(positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
    """(T, J, 3) positions and velocities -> (T, J * 6) rows in the authors' per-joint layout."""
    positions = np.asarray(positions)
    return np.concatenate([positions, np.asarray(velocities)], axis=2).reshape(positions.shape[0], -1)


def position_columns(n_joints: int, with_velocities: bool) -> np.ndarray:
    """Indices of the J * 3 position values in a row of J * 3 (positions) or J * 6 values."""
    if not with_velocities:
        return np.arange(3 * n_joints)
    return (6 * np.arange(n_joints)[:, None] + np.arange(3)[None, :]).reshape(-1)

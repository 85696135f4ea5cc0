"""Reading motion files (`gesture-robot generate` output) and writing retargeted angle files.

MOTION.npz: `positions` (T, J, 3), `joint_names` (J,), `fps` (scalar); other keys ignored.
ANGLES.npz: `angles` (T, n) rad in robot joint order, `human_angles` (T, n) the raw IK angles,
`joint_names` (n,), `fps`, `pos_min` / `pos_max` (n,), `robot` (the robot file's name),
`mapping` (the skeleton mapping used); optionally `commanded` (cycles, n) at `control_rate_hz`,
what the safety layer would send.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesture_robot.errors import ConfigError


@dataclass(frozen=True)
class Motion:
    positions: np.ndarray  # (T, J, 3) float64, skeleton units
    joint_names: tuple[str, ...]  # (J,)
    fps: float


def load_motion(path: str | Path) -> Motion:
    """Read and check a MOTION.npz; every problem is a `ConfigError` naming the file and key."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(path, None, "motion file not found", "give the .npz written by `gesture-robot generate`")
    try:
        with np.load(path, allow_pickle=False) as data:
            contents = {key: data[key] for key in data.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise ConfigError(path, None, f"not a readable .npz ({exc})", "write it with `gesture-robot generate`") from exc
    for key in ("positions", "joint_names", "fps"):
        if key not in contents:
            raise ConfigError(path, key, "missing", "write the file with `gesture-robot generate`")
    positions = np.asarray(contents["positions"], dtype=np.float64)
    names = tuple(str(n) for n in np.atleast_1d(contents["joint_names"]))
    if positions.ndim == 2 and positions.shape[1] == 3 * len(names):
        positions = positions.reshape(positions.shape[0], len(names), 3)
    if positions.ndim != 3 or positions.shape[1:] != (len(names), 3):
        raise ConfigError(
            path,
            "positions",
            f"shape {positions.shape} does not match {len(names)} joint names x 3",
            "positions must be (frames, joints, 3) in the order of joint_names",
        )
    if positions.shape[0] == 0:
        raise ConfigError(path, "positions", "no frames", "generate motion from a longer speech file")
    fps = float(np.asarray(contents["fps"]))
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(path, "fps", f"{fps} is not a frame rate", "it must be a positive number (20 for the model)")
    return Motion(positions, names, fps)


@dataclass(frozen=True)
class JointTraces:
    """What an angles file and its plot both show: robot and human angles per joint, over time,
    inside the limits; and what the safety layer would send, where it was run."""

    angles: np.ndarray  # (T, n) rad, robot joint order
    human_angles: np.ndarray  # (T, n) rad, the raw IK angles
    joint_names: tuple[str, ...]  # (n,)
    fps: float
    pos_min: np.ndarray  # (n,) rad
    pos_max: np.ndarray  # (n,) rad
    commanded: np.ndarray | None = None  # (cycles, n) rad, one row per control period
    control_period_s: float | None = None  # given with `commanded`

    def __post_init__(self) -> None:
        if self.commanded is not None and self.control_period_s is None:
            raise ValueError("JointTraces: commanded needs control_period_s (one row per control cycle)")


def save_angles(path: str | Path, traces: JointTraces, robot_name: str, mapping_name: str) -> None:
    """Write ANGLES.npz atomically (a partial file never replaces a good one); `commanded`, where
    the traces have it, is stored with its `control_rate_hz`."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npz")
    extra: dict[str, np.ndarray | np.float64] = {}
    if traces.commanded is not None and traces.control_period_s is not None:
        extra = {"commanded": traces.commanded, "control_rate_hz": np.float64(1.0 / traces.control_period_s)}
    np.savez(
        tmp,
        allow_pickle=False,  # numbers and strings only: nothing to pickle (np.load refuses pickles anyway)
        angles=traces.angles,
        human_angles=traces.human_angles,
        joint_names=np.array(traces.joint_names),
        fps=np.float64(traces.fps),
        pos_min=traces.pos_min,
        pos_max=traces.pos_max,
        robot=np.array(robot_name),
        mapping=np.array(mapping_name),
        **extra,
    )
    os.replace(tmp, path)

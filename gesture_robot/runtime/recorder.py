"""`--record OUT.npz`: every command sent to the bus, at the control rate, with the limits in force.

Why: a lab logs its sessions, and a test checks every limit from the file alone. Arrays grow in
chunks of `chunk_frames` so appending in the control loop copies into preallocated memory.

File keys: `t` (frames,) s since start; `joint_names` (joints,) str; `commanded` (frames, joints)
rad; `present` (frames, joints) rad, NaN where the bus did not report; `pos_min`, `pos_max`
(joints,) rad; `vel_max` rad/s; `acc_max` rad/s²; `jerk_max` rad/s³; `control_period_s` ();
`speaking` (frames,) bool: speech activity at that command; `utterance_start_t` (utterances,) s:
when each file of speak mode started to be heard (on the same time axis as `t`).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from gesture_robot.atomic_file import atomic_output
from gesture_robot.description import RobotDescription

log = logging.getLogger(__name__)


class CommandRecorder:
    def __init__(self, robot: RobotDescription, control_period_s: float, chunk_frames: int = 6000):
        self.robot = robot
        self.control_period_s = control_period_s
        self._chunk = chunk_frames
        n = len(robot.joints)
        self._t = np.zeros(chunk_frames)
        self._commanded = np.zeros((chunk_frames, n))
        self._present = np.full((chunk_frames, n), np.nan)
        self._speaking = np.zeros(chunk_frames, dtype=bool)
        self.frames = 0
        self.utterance_start_t: list[float] = []

    def _grow(self) -> None:
        extra = self._chunk
        self._t = np.concatenate([self._t, np.zeros(extra)])
        self._commanded = np.concatenate([self._commanded, np.zeros((extra, self._commanded.shape[1]))])
        self._present = np.concatenate([self._present, np.full((extra, self._present.shape[1]), np.nan)])
        self._speaking = np.concatenate([self._speaking, np.zeros(extra, dtype=bool)])

    def append(self, t_s: float, commanded_rad: np.ndarray, present_rad: np.ndarray | None,
               speaking: bool) -> None:
        if self.frames == self._t.size:
            self._grow()
        i = self.frames
        self._t[i] = t_s
        self._commanded[i] = commanded_rad
        if present_rad is not None:
            self._present[i] = present_rad
        self._speaking[i] = speaking
        self.frames += 1

    @property
    def commanded(self) -> np.ndarray:
        return self._commanded[:self.frames]

    def save(self, path: str | Path) -> Path:
        """Write atomically (temp file + rename) so a crash never leaves half a file."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        r = self.robot
        with atomic_output(path) as stream:
            np.savez(stream, t=self._t[:self.frames], joint_names=np.array(r.joint_names),
                     commanded=self.commanded, present=self._present[:self.frames],
                     speaking=self._speaking[:self.frames], pos_min=r.pos_min, pos_max=r.pos_max,
                     vel_max=r.vel_max, acc_max=r.acc_max, jerk_max=r.jerk_max,
                     control_period_s=np.float64(self.control_period_s),
                     utterance_start_t=np.array(self.utterance_start_t, dtype=np.float64))
        log.info("recorded %d commands (%.1f s) to %s", self.frames,
                 self.frames * self.control_period_s, path)
        return path

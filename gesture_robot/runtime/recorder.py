"""`--record OUT.npz`: what really went to the bus and when, with the servos' reported positions.

Why: a lab logs its sessions, and a test checks every limit from the file alone, at the times
the commands really left (a record of the limiter's intentions would pass a run in which the
bus sent something else, or sent it late).

One row per control cycle. File keys: `t` (frames,) s since start: the cycle's time;
`commanded` (frames, joints) rad: the command of that cycle; `sent` (frames,) bool: whether it
reached the bus (False: the bus refused it, the port was gone, or the cycle came too soon after
a late write); `sent_t` (frames,) s: when it left (the bus's stamp just before the wire write; the write's
return where the bus has no wire), NaN when not sent; `sent_end_t` (frames,) s: the bus's stamp
just after the wire write returned (the bytes left between the two; NaN where not sent or no
wire); `limited_t`
(frames,) s: the send time the limiter bounded it for (its divided differences over these times
are inside every limit, exactly); `late` (frames,) bool: the wire write returned more than twice the
bus's write budget after that time (the thread was preempted inside the write), so it may have
left late; the limiter bounded what followed from its return (and sent nothing until the servos
stood), but this command's own acceleration and jerk at its real time (and the next one's
jerk) are outside that guarantee; `present` (frames, joints) rad, NaN
where the bus did not
report; `present_t` (frames,) s: when they were read (NaN: no read that cycle); `speaking`
(frames,) bool; `joint_names` (joints,) str; `pos_min`, `pos_max` rad, `vel_max` rad/s,
`acc_max` rad/s², `jerk_max` rad/s³ (joints,); `control_period_s` (); `hold_gap_s` (): after a
gap this long the servos stood at their last goal (`gesture_robot.control.limits.held_segments`);
`utterance_start_t` (utterances,) s: when each file of speak mode started to be heard;
`origin_s` (): the control loop's clock at t = 0 (the real daemon's is time.monotonic, so a record
lines up with other logs of the same machine, e.g. the emulator's received goals);
`reseed` (frames, joints) rad: NaN, except where the limiter restarted at rest from the servos'
positions before that cycle's command (the first cycle: where it started; then reconnects and
servos back from a power loss); `applied` (frames, joints) bool: the command was sent and that
joint's servo applied it: False for a servo left out of the write (silent) and for every command
sent to one between the last check that found it holding and the check that found it without
power, reset or silent (the bus reports those afterwards, `ServoBus.take_unapplied`: not known
to be applied; a servo that only stopped answering still heard them); `carried` (frames, joints)
bool: the write carried that joint's goal (False only for a servo left out of it), never revised
afterwards: what reached the wire, by which a judge matches the goals a servo received to writes.
`limit_ratios(record)` checks a record against its limits.

Crash safety: with a path, rows are written every `flush_every_s` (1 s) by a background thread
to `OUT.npz.chunks/`, one small file per chunk, each written atomically and fsynced; a SIGKILL or
an out-of-memory kill loses at most the last second, and `load_record(OUT.npz)` reads the chunks
when the final file is missing. A clean end writes OUT.npz (atomically) and removes the chunks.
The path is checked when the recorder is made: a directory or an unwritable place is a one-line
`ConfigError` at start, not a lost record at exit.
"""

from __future__ import annotations

import logging
import os
import shutil
import threading
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from gesture_robot.atomic_file import atomic_output
from gesture_robot.control.limiter import HOLD_GAP_PERIODS
from gesture_robot.description import RobotDescription
from gesture_robot.errors import ConfigError

log = logging.getLogger(__name__)

#: How often rows reach the disk: what a crash may lose at most.
FLUSH_EVERY_S = 1.0
_ROW_KEYS = (
    "t",
    "commanded",
    "sent",
    "sent_t",
    "sent_end_t",
    "limited_t",
    "late",
    "present",
    "present_t",
    "speaking",
    "reseed",
    "applied",
    "carried",
)


def chunk_folder(path: Path) -> Path:
    """Where the crash-safe chunks of a record at `path` live while it is being written."""
    return path.with_name(path.name + ".chunks")


def check_record_path(path: str | Path) -> Path:
    """`path` can take a record: not a directory, its folder exists (or can be made) and is
    writable. A one-line ConfigError naming the path and the fix otherwise."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(path, "--record", "is a directory", "give a file name, e.g. --record run.npz")
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            path, "--record", f"cannot create its folder ({exc.strerror})", "choose a folder you can write to"
        ) from None
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise ConfigError(path, "--record", f"folder {folder} is not writable", "choose a folder you can write to")
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(path, "--record", "the file exists and is not writable", "remove it or choose another name")
    return path


class CommandRecorder:
    """Rows appended by the control thread (no allocation but a new block every `block_frames`);
    with `path`, flushed to crash-safe chunks by a background thread (module docstring)."""

    def __init__(
        self,
        robot: RobotDescription,
        control_period_s: float,
        path: str | Path | None = None,
        block_frames: int = 6000,
        flush_every_s: float = FLUSH_EVERY_S,
    ):
        self.robot = robot
        self.control_period_s = control_period_s
        self.path = check_record_path(path) if path is not None else None
        self._block_frames = block_frames
        self._n = len(robot.joints)
        self._blocks: list[dict[str, np.ndarray]] = []
        self._lock = threading.Lock()
        self.frames = 0
        self._flushed = 0
        self._chunks = 0
        self.utterance_start_t: list[float] = []
        self.origin_s = float("nan")  # set by the control loop at its first cycle
        self._meta_origin_s = float("nan")  # the origin the meta chunk on disk holds
        self._stop = threading.Event()
        self._writer: threading.Thread | None = None
        if self.path is not None:
            folder = chunk_folder(self.path)
            shutil.rmtree(folder, ignore_errors=True)  # a previous run's leftovers
            try:
                folder.mkdir()
                self._write_chunk(folder, "meta", self._meta())
            except OSError as exc:
                raise ConfigError(
                    self.path,
                    "--record",
                    f"cannot write beside it ({exc.strerror})",
                    "choose a folder you can write to",
                ) from None
            self._writer = threading.Thread(
                target=self._flush_loop, args=(flush_every_s,), name="record-writer", daemon=True
            )
            self._writer.start()

    # -- rows --
    def _new_block(self) -> dict[str, np.ndarray]:
        k, n = self._block_frames, self._n
        return {
            "t": np.zeros(k),
            "commanded": np.zeros((k, n)),
            "sent": np.zeros(k, dtype=bool),
            "late": np.zeros(k, dtype=bool),
            "sent_t": np.full(k, np.nan),
            "sent_end_t": np.full(k, np.nan),
            "limited_t": np.full(k, np.nan),
            "present": np.full((k, n), np.nan),
            "present_t": np.full(k, np.nan),
            "speaking": np.zeros(k, dtype=bool),
            "reseed": np.full((k, n), np.nan),
            "applied": np.zeros((k, n), dtype=bool),
            "carried": np.zeros((k, n), dtype=bool),
        }

    def append(
        self,
        t_s: float,
        commanded_rad: np.ndarray,
        present_rad: np.ndarray | None,
        speaking: bool,
        sent_t_s: float | None = None,
        limited_t_s: float | None = None,
        sent_end_t_s: float | None = None,
        present_t_s: float | None = None,
        reseed_rad: np.ndarray | None = None,
        late: bool = False,
        applied: np.ndarray | None = None,
    ) -> None:
        """One cycle: its time, its command, the present positions read (or None), speech, when
        the command left (None: it did not), for which time the limiter bounded it, where
        the limiter was re-seeded before it (NaN / None: not), and which joints' servos it went
        to (None: all of them when it was sent; `mark_unapplied` may clear them later)."""
        with self._lock:
            block_index, row = divmod(self.frames, self._block_frames)
            if block_index == len(self._blocks):
                self._blocks.append(self._new_block())
            block = self._blocks[block_index]
            block["t"][row] = t_s
            block["commanded"][row] = commanded_rad
            block["sent"][row] = sent_t_s is not None
            block["carried"][row] = (sent_t_s is not None) & (True if applied is None else applied)
            block["applied"][row] = block["carried"][row]
            block["sent_t"][row] = np.nan if sent_t_s is None else sent_t_s
            block["sent_end_t"][row] = np.nan if sent_end_t_s is None else sent_end_t_s
            block["limited_t"][row] = np.nan if limited_t_s is None else limited_t_s
            if present_rad is not None:
                block["present"][row] = present_rad
                block["present_t"][row] = t_s if present_t_s is None else present_t_s
            block["speaking"][row] = speaking
            block["late"][row] = late
            if reseed_rad is not None:
                block["reseed"][row] = reseed_rad
            self.frames += 1

    def mark_unapplied(self, joint_index: int, since_t_s: float) -> None:
        """The servo of joint `joint_index` applied none of the commands sent at or after
        `since_t_s` (s since start; it was found without power, reset or silent): those rows
        are marked not applied (`carried` keeps what the writes held). Rows already in a crash
        chunk keep their mark there."""
        with self._lock:
            for frame in range(self.frames - 1, -1, -1):
                block_index, row = divmod(frame, self._block_frames)
                block = self._blocks[block_index]
                if block["t"][row] < since_t_s - self.control_period_s:
                    break
                if not np.isnan(block["sent_t"][row]) and block["sent_t"][row] >= since_t_s:
                    block["applied"][row, joint_index] = False

    def rows(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        """Rows [start, stop) of every per-cycle key, concatenated."""
        with self._lock:
            stop = self.frames if stop is None else stop
            parts: dict[str, list[np.ndarray]] = {key: [] for key in _ROW_KEYS}
            for index in range(
                start // self._block_frames, (stop - 1) // self._block_frames + 1 if stop > start else 0
            ):
                lo = max(start, index * self._block_frames) - index * self._block_frames
                hi = min(stop, (index + 1) * self._block_frames) - index * self._block_frames
                for key in _ROW_KEYS:
                    parts[key].append(self._blocks[index][key][lo:hi].copy())
        return {key: np.concatenate(values) if values else self._new_block()[key][:0] for key, values in parts.items()}

    @property
    def commanded(self) -> np.ndarray:
        return self.rows()["commanded"]

    def _meta(self) -> dict[str, np.ndarray | np.float64]:
        r = self.robot
        return {
            "joint_names": np.array(r.joint_names),
            "pos_min": r.pos_min,
            "pos_max": r.pos_max,
            "vel_max": r.vel_max,
            "acc_max": r.acc_max,
            "jerk_max": r.jerk_max,
            "control_period_s": np.float64(self.control_period_s),
            "hold_gap_s": np.float64(HOLD_GAP_PERIODS * self.control_period_s),
            "origin_s": np.float64(self.origin_s),
        }

    # -- disk --
    def _write_chunk(self, folder: Path, name: str, arrays: Mapping[str, np.ndarray | np.float64]) -> None:
        with atomic_output(folder / f"{name}.npz") as stream:
            np.savez(stream, allow_pickle=False, **arrays)  # numbers and strings: nothing to pickle

    def _flush_loop(self, every_s: float) -> None:
        while not self._stop.wait(every_s):
            self.flush()

    def flush(self) -> None:
        """Write the rows not yet on disk as one chunk (the writer thread calls it every second)."""
        if self.path is None:
            return
        folder = chunk_folder(self.path)
        stop = self.frames
        if stop == self._flushed:
            return
        try:
            if not self._meta_origin_s == self.origin_s:  # set since (rows exist: the loop has run)
                self._write_chunk(folder, "meta", self._meta())
                self._meta_origin_s = self.origin_s
            self._write_chunk(folder, f"rows_{self._chunks:06d}", self.rows(self._flushed, stop))
        except OSError as exc:
            log.error(
                "record: cannot write %s (%s); the rows stay in memory for the final file",
                folder,
                exc.strerror,
            )
            return
        self._chunks += 1
        self._flushed = stop

    def save(self, path: str | Path | None = None) -> Path:
        """Write the whole record atomically (temp file + rename) and remove the chunks."""
        self._stop.set()
        if self._writer is not None:
            self._writer.join(timeout=5.0)
        path = Path(path) if path is not None else self.path
        if path is None:
            raise ValueError("CommandRecorder.save needs a path (none was given at construction)")
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path) as stream:
            np.savez(
                stream,
                allow_pickle=False,  # numbers and strings: nothing to pickle (np.load refuses pickles anyway)
                **self.rows(),
                **self._meta(),
                utterance_start_t=np.array(self.utterance_start_t, dtype=np.float64),
            )
        if self.path is not None:
            shutil.rmtree(chunk_folder(self.path), ignore_errors=True)
        log.info("recorded %d commands (%.1f s) to %s", self.frames, self.frames * self.control_period_s, path)
        return path


def load_record(path: str | Path) -> dict[str, np.ndarray]:
    """A record as a dict of arrays: OUT.npz, or, after a crash, what its chunks hold."""
    path = Path(path)
    if path.exists():
        with np.load(path) as data:
            return {key: data[key] for key in data.files}
    folder = chunk_folder(path)
    if not (folder / "meta.npz").exists():
        raise FileNotFoundError(f"{path}: no record and no chunks of one ({folder})")
    with np.load(folder / "meta.npz") as data:
        record = {key: data[key] for key in data.files}
    chunks = sorted(folder.glob("rows_*.npz"))
    parts: dict[str, list[np.ndarray]] = {key: [] for key in _ROW_KEYS}
    for chunk in chunks:
        with np.load(chunk) as data:
            for key in _ROW_KEYS:
                parts[key].append(data[key])
    for key, values in parts.items():
        record[key] = np.concatenate(values) if values else np.zeros(0)
    record["utterance_start_t"] = np.zeros(0)
    return record


def limit_ratios(record: dict[str, np.ndarray]) -> dict[str, float]:
    """Worst |value| / limit of position excess, velocity, acceleration and jerk of the commands
    that left, over the times the limiter bounded them for (`limited_t`), per joint, from rest
    at each re-seed and with the servos' holds after gaps (`held_segments`): <= 1 everywhere is a
    run that kept every limit. Position: distance past a limit in rad (0 inside). A `late`
    write's own acceleration and jerk, and the next one's jerk, are left out (see the keys)."""
    from gesture_robot.control.limits import divided_differences, held_segments

    sent = record["sent"].astype(bool)
    times, commanded, reseed = record["limited_t"][sent], record["commanded"][sent], record["reseed"]
    late = record["late"][sent].astype(bool)
    # Per sent sample: whether its acceleration / jerk is inside the limiter's guarantee.
    exact = {
        "velocity": np.ones(times.size, dtype=bool),
        "acceleration": ~late,
        "jerk": ~(late | np.concatenate(([False], late[:-1]))),
    }
    reseed_rows = np.flatnonzero(sent)
    period, hold_gap = float(record["control_period_s"]), float(record["hold_gap_s"])
    worst = {"position": 0.0, "velocity": 0.0, "acceleration": 0.0, "jerk": 0.0}
    outside = np.maximum(record["pos_min"] - commanded, commanded - record["pos_max"])
    limits = (record["vel_max"], record["acc_max"], record["jerk_max"])
    # A re-seed of every joint restarts the limiter's clock one period before the next command;
    # one of some joints only restarts those at rest as of the previous commands' own times.
    full_seed = np.isfinite(reseed).all(axis=1)
    for joint in range(commanded.shape[1]):
        # Seeds between sent commands apply to the next sent one.
        seeds = np.full(times.size, np.nan)
        seed_full = np.zeros(times.size, dtype=bool)
        last_seed, last_full, k = np.nan, False, 0
        for row in range(reseed.shape[0]):
            if np.isfinite(reseed[row, joint]):
                last_seed, last_full = reseed[row, joint], bool(full_seed[row])
            if k < reseed_rows.size and row == reseed_rows[k]:
                seeds[k], seed_full[k] = last_seed, last_full
                last_seed, last_full, k = np.nan, False, k + 1
        worst["position"] = max(worst["position"], _position_excess(outside[:, joint], seeds, record, joint))
        starts = [int(s) for s in np.flatnonzero(np.isfinite(seeds))]
        if not starts or starts[0] != 0:
            starts = [0] + starts
        for begin, end in zip(starts, starts[1:] + [times.size]):
            seed = seeds[begin] if np.isfinite(seeds[begin]) else commanded[begin, joint]
            if np.isfinite(seeds[begin]) and not seed_full[begin] and begin >= 3:
                # At rest at the seed as of the three commands before (their times, the seed's value).
                lead_t, lead = times[begin - 3 : begin], 3
            else:
                # The seed sits one period before the segment's first command.
                lead_t, lead = np.array([times[begin] - period]), 1
            for t, p, first in held_segments(
                np.concatenate((lead_t, times[begin:end])),
                np.concatenate((np.full(lead, seed), commanded[begin:end, joint])),
                period,
                hold_gap,
            ):
                real = t.size - 3
                sample = begin - lead + first + np.arange(real)  # index into the sent samples
                for name, rate, limit in zip(("velocity", "acceleration", "jerk"), divided_differences(t, p), limits):
                    keep = np.ones(real, dtype=bool)
                    inside = sample >= 0
                    keep[inside] = exact[name][sample[inside]]
                    values = np.abs(rate[-real:])[keep] if rate.size >= real else np.zeros(0)
                    if values.size:
                        worst[name] = max(worst[name], float(np.max(values)) / limit[joint])
    return worst


def _position_excess(
    outside_rad: np.ndarray, seeds_rad: np.ndarray, record: dict[str, np.ndarray], joint: int
) -> float:
    """Worst distance (rad) a sent command went past joint `joint`'s limits beyond where it came
    from: a joint re-seeded outside (a sag, a start there) may come back in, never go further
    out than its re-seed or the command before (`control.planner.position_bounds`)."""
    seed_outside = np.maximum(record["pos_min"][joint] - seeds_rad, seeds_rad - record["pos_max"][joint])
    allowed, worst = 0.0, 0.0
    for k in range(outside_rad.size):
        if np.isfinite(seed_outside[k]):
            allowed = max(0.0, float(seed_outside[k]))
        worst = max(worst, float(outside_rad[k]) - allowed)
        allowed = max(0.0, float(outside_rad[k]))
    return worst

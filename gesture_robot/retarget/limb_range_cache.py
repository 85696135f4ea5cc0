"""Limb-range calibrations kept on disk, so building a Retargeter costs a file read, not the walk.

`limb_range.LimbRanges.calibrate` walks every limb out on the robot's solver (0.35-0.55 s on this
project's 2-core machine, 0.6-1.2 s when it is loaded; OP3's, on both its elbows' bends, twice
that), and every process that builds a Retargeter (the daemon, `say --sim`, `render`, `retarget`)
did it again at start. The scales it finds are
a pure function of what it reads, so an entry is keyed by a SHA-256 of all of that
(`calibration_key`): the robot's compiled body model as MuJoCo holds it (its MJB bytes: bodies,
joints, axes, ranges, every kinematic figure, whatever file it came from), the robot file's joint
order and chains, the soft limits (range, rest, gain, offset, knee margin) and the solve's start,
the limb spreads of the neutral the retargeter uses (a model's stored one, the mapping file's: the
only part of a neutral the walk reads, so two models of one skeleton with other tables get other
entries), the source of the retargeting code (`gesture_robot/retarget/*.py`:
the solver's and the walk's constants), the MuJoCo and numpy versions and `CACHE_FORMAT`. A
changed robot file, model, mapping or code is another key, never the stale entry.

An entry is a small JSON file (its key and, per limb, its `BEARINGS` scales; floats written as
`repr` reads them back bit for bit), written atomically (`atomic_file.atomic_output`: two
processes starting at once each leave a whole file). One that cannot be read, holds another key
or scales out of 0..1 is recalibrated with one warning line and rewritten; a cache folder that
cannot be written is warned about once and the process calibrates in memory.

Where: `paths.user_cache_dir()/limb_ranges` (`$GESTURE_ROBOT_CACHE`, else `$XDG_CACHE_HOME/gesture-robot`,
default `~/.cache/gesture-robot`; `GESTURE_ROBOT_CACHE=off` turns caching off).
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gesture_robot.atomic_file import atomic_output
from gesture_robot.paths import CACHE_ENV, source_digest, user_cache_dir
from gesture_robot.retarget.neutral import BEARINGS, LimbSpread

if TYPE_CHECKING:
    from gesture_robot.retarget.chain_solver import ChainSolver
    from gesture_robot.retarget.soft_limits import SoftLimits

log = logging.getLogger(__name__)

#: Bumped when an entry's layout or meaning changes.
CACHE_FORMAT = 1
SUBFOLDER = "limb_ranges"


@functools.cache
def retarget_code_digest() -> str:
    """SHA-256 over the source of gesture_robot/retarget/*.py: the walk's and the solver's constants and code."""
    return source_digest(Path(__file__).resolve().parent)


def _model_digest(solver: "ChainSolver") -> str:
    """SHA-256 of the compiled body model's MJB bytes (deterministic for one model and MuJoCo version)."""
    import mujoco

    buffer = np.zeros(mujoco.mj_sizeModel(solver.model), dtype=np.uint8)
    mujoco.mj_saveModel(solver.model, None, buffer)
    return hashlib.sha256(buffer.tobytes()).hexdigest()


def calibration_key(solver: "ChainSolver", soft: "SoftLimits", spreads: tuple[LimbSpread, ...]) -> str:
    """Everything the calibration's scales depend on, hashed (the entry's name)."""
    import mujoco

    robot = solver.robot
    arrays = (soft.pos_min, soft.pos_max, soft.rest, soft.gain, soft.offset, soft.margin, solver.initial)
    parts = {
        "format": CACHE_FORMAT,
        "code": retarget_code_digest(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "model": _model_digest(solver),
        "joints": list(robot.joint_names),
        "chains": sorted((name, list(joints)) for name, joints in robot.chains.items()),
        "soft": [np.asarray(a, dtype=np.float64).tobytes().hex() for a in arrays],
        "spreads": [[s.limb, [repr(c) for c in s.direction], [repr(r) for r in s.reach_rad]] for s in spreads],
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


class LimbRangeCache:
    """Calibrations under `directory`, one JSON file each, named by its key."""

    def __init__(self, directory: str | Path):
        self.directory = Path(directory)
        self._write_failed = False

    def entry_path(self, key: str) -> Path:
        return self.directory / f"{key}.json"

    def load(self, key: str, limbs: set[str]) -> dict[str, np.ndarray] | None:
        """The stored scales per limb (BEARINGS,) for `key`, or None (absent; unreadable or wrong: warned)."""
        path = self.entry_path(key)
        try:
            text = path.read_text(encoding="utf-8")
        except (FileNotFoundError, NotADirectoryError):  # none yet, or no folder there (warned on writing)
            return None
        except (OSError, UnicodeDecodeError) as exc:
            log.warning("limb-range cache: %s is unreadable (%s); calibrating again", path, exc)
            return None
        scales = _parsed(text, key, limbs)
        if scales is None:
            log.warning("limb-range cache: %s is not a whole entry for its name; calibrating again", path)
        return scales

    def store(self, key: str, scales: dict[str, np.ndarray]) -> None:
        """Write the entry atomically; a folder that cannot be written is warned about once, then left."""
        entry = {"format": CACHE_FORMAT, "key": key, "scales": {n: [float(s) for s in v] for n, v in scales.items()}}
        try:
            with atomic_output(self.entry_path(key)) as stream:
                stream.write((json.dumps(entry, sort_keys=True) + "\n").encode())
        except OSError as exc:
            if not self._write_failed:
                log.warning(
                    "limb-range cache: cannot write under %s (%s); calibrating in memory, each start "
                    "(set %s to a writable folder, or to 'off')",
                    self.directory,
                    exc,
                    CACHE_ENV,
                )
            self._write_failed = True


def _parsed(text: str, key: str, limbs: set[str]) -> dict[str, np.ndarray] | None:
    """An entry's scales if it is whole: this format, this key, every limb asked for, BEARINGS finite scales in 0..1."""
    try:
        entry = json.loads(text)
    except ValueError:
        return None
    if not isinstance(entry, dict) or entry.get("format") != CACHE_FORMAT or entry.get("key") != key:
        return None
    scales = entry.get("scales")
    if not isinstance(scales, dict) or set(scales) != limbs:
        return None
    found = {}
    for name, values in scales.items():
        if not isinstance(values, list) or len(values) != BEARINGS:
            return None
        if not all(_is_scale(v) for v in values):
            return None
        found[name] = np.array(values, dtype=np.float64)
    return found


def _is_scale(value: object) -> bool:
    """A finite number in 0..1 (a bool is not one)."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    return number and math.isfinite(value) and 0.0 <= value <= 1.0  # type: ignore[arg-type, operator]


#: The caches made in this process, per folder (so a folder that cannot be written is warned about once).
_CACHES: dict[Path, LimbRangeCache] = {}


def default_limb_range_cache() -> LimbRangeCache | None:
    """The user's limb-range cache (`paths.user_cache_dir()/limb_ranges`); None where caching is off."""
    base = user_cache_dir()
    if base is None:
        return None
    directory = base / SUBFOLDER
    if directory not in _CACHES:
        _CACHES[directory] = LimbRangeCache(directory)
    return _CACHES[directory]

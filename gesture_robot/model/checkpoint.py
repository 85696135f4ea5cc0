"""The on-disk checkpoint: one zip file with JSON metadata and named arrays, versioned and checked.

Why this layout:
- Nothing is unpickled: arrays are `.npy` members read with `allow_pickle=False` and the
  metadata is JSON, so opening a checkpoint never runs code from the file.
- numpy alone reads it, so the streaming path (`streaming.load_streamer`) starts without
  importing torch (about a second of start-up saved).
- zip checks a CRC-32 per member and a SHA-256 over metadata and arrays is stored too, so a
  truncated or corrupt file is refused instead of giving wrong poses.

Members: `gesture_robot_model.json` = {"format", "format_version", "metadata", "sha256",
"arrays": [names]} and `arrays/<name>.npy` for each array (float32 weights, int64 counters).
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gesture_robot.atomic_file import atomic_output
from gesture_robot.errors import CheckpointError, ConfigError

if TYPE_CHECKING:
    from gesture_robot.model.protocol import PoseModel

log = logging.getLogger(__name__)

FORMAT_NAME = "gesture-robot-model"
#: Bump when a change would make older code misread a file; older files stay loadable.
#: 2: an optional "sampler" (metadata config + sampler.* arrays) that version-1 code
#: would refuse with an unclear message, so it is told to upgrade instead.
FORMAT_VERSION = 2
HEADER_MEMBER = "gesture_robot_model.json"
ARRAY_PREFIX = "arrays/"
#: Most bytes a checkpoint may unpack to, and most it may unpack to per byte on disk. Our writer
#: stores members uncompressed (ratio 1); a zip bomb (3.4 MB of deflated zeros declaring 6.6 GB)
#: is refused from the sizes its directory declares, before anything is decompressed.
MAX_UNPACKED_BYTES = 2 * 1024**3
MAX_UNPACK_RATIO = 20.0
#: Frame rates and context lengths a model may declare. Every recipe runs at 20 fps (Kucherenko
#: et al. 2019, Sec. 3.1); the paper's context is 30 past and 30 future frames. The bounds leave
#: room for other models while refusing values that would allocate without end (1e9 frames).
FPS_RANGE = (1.0, 200.0)
MAX_CONTEXT_FRAMES = 1000


def _digest(metadata_json: str, arrays: dict[str, np.ndarray]) -> str:
    digest = hashlib.sha256(metadata_json.encode("utf-8"))
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{array.dtype.str}|{array.shape}|".encode("utf-8"))
        digest.update(array.tobytes())
    return digest.hexdigest()


def write_checkpoint(path: str | Path, metadata: dict[str, Any], arrays: dict[str, np.ndarray]) -> Path:
    """Write atomically: a temporary file in the same folder, fsync, then rename over `path`.

    A crash mid-write leaves the old file (or none), never a half-written one.
    """
    path = Path(path)
    if not path.parent.exists():
        raise CheckpointError(f"{path}: folder {path.parent} does not exist; create it or choose another path")
    plain = {name: np.ascontiguousarray(array) for name, array in arrays.items()}
    metadata_json = json.dumps(metadata, sort_keys=True)
    header = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "metadata": metadata,
        "arrays": sorted(plain),
        "sha256": _digest(metadata_json, plain),
    }
    with atomic_output(path) as stream:
        with zipfile.ZipFile(stream, "w", compression=zipfile.ZIP_STORED) as archive:
            archive.writestr(HEADER_MEMBER, json.dumps(header, sort_keys=True, indent=1))
            for name, array in plain.items():
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, array, allow_pickle=False)
                archive.writestr(f"{ARRAY_PREFIX}{name}.npy", buffer.getvalue())
    log.info("saved model checkpoint %s", path)
    return path


def _read_header(archive: zipfile.ZipFile, path: Path) -> dict[str, Any]:
    if HEADER_MEMBER not in archive.namelist():
        raise CheckpointError(f"{path}: not a gesture-robot model checkpoint (no {HEADER_MEMBER})")
    header = json.loads(archive.read(HEADER_MEMBER))
    if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
        raise CheckpointError(f"{path}: not a gesture-robot model checkpoint (no '{FORMAT_NAME}' marker)")
    version = header.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {version} is newer than this gesture-robot "
            f"reads (up to {FORMAT_VERSION}); upgrade gesture-robot"
        )
    return header


def _check_sizes(archive: zipfile.ZipFile, path: Path) -> None:
    """Refuse a file whose members declare more than the bounds above (a zip bomb)."""
    declared = sum(info.file_size for info in archive.infolist())
    on_disk = max(1, path.stat().st_size)
    if declared > MAX_UNPACKED_BYTES or declared > MAX_UNPACK_RATIO * on_disk:
        raise CheckpointError(
            f"{path}: unpacks to {declared / 1e6:.0f} MB from {on_disk / 1e6:.1f} MB on disk, "
            f"more than a model checkpoint holds; it is not one written by gesture-robot"
        )


def _check_timing(metadata: dict[str, Any], path: Path) -> None:
    """Frame rate and context lengths inside the bounds above (a checksum proves integrity, not sense)."""
    fps = metadata.get("fps")
    low, high = FPS_RANGE
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not low <= fps <= high:
        raise CheckpointError(
            f"{path}: metadata 'fps' = {fps!r} is outside {low:g}..{high:g}; "
            "the file was not written by gesture-robot train or import-iva19, write it again"
        )
    for key in ("past_frames", "future_frames"):
        value = metadata.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_CONTEXT_FRAMES:
            raise CheckpointError(
                f"{path}: metadata '{key}' = {value!r} is not a frame count in "
                f"0..{MAX_CONTEXT_FRAMES}; write the checkpoint again"
            )


def log_loaded(model: PoseModel, path: str | Path) -> None:
    """The one line a loaded model is logged with (kind, file, joints, window), whichever loader read it."""
    log.info(
        "loaded %s model %s (%d joints, %d+1+%d frames)",
        model.kind,
        path,
        model.n_joints,
        model.past_frames,
        model.future_frames,
    )


@contextmanager
def describing_a_model(path: str | Path) -> Iterator[None]:
    """Around building a model from a checkpoint's content: what the builder raises for content that
    describes no valid model (a key missing, a shape that does not fit, a bad recipe) becomes one
    `CheckpointError` naming the file. The one check of that kind, for every loader."""
    try:
        yield
    except ConfigError as exc:
        raise CheckpointError(f"{path}: the feature recipe stored in the checkpoint is invalid ({exc})") from exc
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, RuntimeError) as exc:
        raise CheckpointError(
            f"{path}: checkpoint content does not describe a valid model ({exc}); write it again"
        ) from exc


def read_checkpoint(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(metadata, arrays) of a checkpoint; `CheckpointError` for missing, corrupt or newer files."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(
            f"{path}: no such model file; give a checkpoint written by "
            "`gesture-robot import-iva19` or `gesture-robot train`"
        )
    try:
        with zipfile.ZipFile(path, "r") as archive:
            _check_sizes(archive, path)
            header = _read_header(archive, path)
            arrays = {
                name: np.lib.format.read_array(
                    io.BytesIO(archive.read(f"{ARRAY_PREFIX}{name}.npy")), allow_pickle=False
                )
                for name in header["arrays"]
            }
    except CheckpointError:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, KeyError, TypeError, EOFError) as exc:
        raise CheckpointError(
            f"{path}: not a readable gesture-robot checkpoint, corrupt or truncated "
            f"({type(exc).__name__}: {exc}); write it again"
        ) from exc
    metadata = header.get("metadata")
    if not isinstance(metadata, dict):
        raise CheckpointError(f"{path}: checkpoint has no metadata (corrupt); write it again")
    if header.get("sha256") != _digest(json.dumps(metadata, sort_keys=True), arrays):
        raise CheckpointError(f"{path}: checksum mismatch, the file is corrupt; write it again")
    _check_timing(metadata, path)
    return metadata, arrays

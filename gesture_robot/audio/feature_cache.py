"""Speech features of dataset files, kept on disk so that each file is analysed once.

`train` and `evaluate` read the same audio files again and again (every run, every DDP rank,
the noisy training copies); the Praat prosody alone takes seconds per minute of audio. An entry
is keyed by everything its content depends on - the recipe (`FeatureRecipe.to_dict()`), the
audio file's bytes (SHA-256), the source of the code that computes features (`gesture_robot/
audio/*.py`), an optional variant (e.g. the noise mixed in) and this format's version - so a
changed file, recipe or extractor is a different key and an old entry is never used for it.

Each entry is written atomically (`atomic_file.atomic_output`), so ranks writing the same entry
at once each leave a whole file. On reading, an entry whose stored key or content digest does
not match (truncated, corrupt, or a hash collision of the name) is recomputed and rewritten,
never trusted.

Where: `$GESTURE_ROBOT_CACHE` if set (`off` disables caching), else
`$XDG_CACHE_HOME/gesture-robot/features` (default `~/.cache/gesture-robot/features`).
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import logging
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from gesture_robot.atomic_file import atomic_output
from gesture_robot.paths import CACHE_ENV, source_digest, user_cache_dir

if TYPE_CHECKING:
    from gesture_robot.audio.recipes import FeatureRecipe

log = logging.getLogger(__name__)

#: Bumped when the entry layout changes.
CACHE_FORMAT = 1
_READ_BLOCK_BYTES = 1 << 20


@dataclass(frozen=True)
class CachedFeatures:
    """What an entry holds: the features (T, F) float32 and the audio's duration in seconds."""

    features: np.ndarray
    audio_seconds: float


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes, read in blocks (audio files can be large)."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(_READ_BLOCK_BYTES), b""):
            digest.update(block)
    return digest.hexdigest()


@functools.cache
def extraction_code_digest() -> str:
    """SHA-256 over the source of gesture_robot/audio/*.py: any change there invalidates every entry."""
    return source_digest(Path(__file__).resolve().parent)


def _content_digest(features: np.ndarray, audio_seconds: float) -> str:
    digest = hashlib.sha256(str(features.shape).encode() + repr(float(audio_seconds)).encode())
    digest.update(np.ascontiguousarray(features, dtype=np.float32).tobytes())
    return digest.hexdigest()


class FeatureCache:
    """Entries under `directory`, one .npz each (features, audio_seconds, key, digest)."""

    def __init__(self, directory: str | Path):
        self.directory = Path(directory)
        self._write_failed = False

    def key(self, audio_path: str | Path, recipe: "FeatureRecipe", variant: str = "") -> str:
        """The entry's name: SHA-256 of format, code, recipe, variant and the file's content."""
        parts = {
            "format": CACHE_FORMAT,
            "code": extraction_code_digest(),
            "recipe": recipe.to_dict(),
            "variant": variant,
            "audio": file_digest(audio_path),
        }
        return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()

    def entry_path(self, key: str) -> Path:
        return self.directory / key[:2] / f"{key}.npz"

    def features(
        self, audio_path: str | Path, recipe: "FeatureRecipe", compute: Callable[[], CachedFeatures], variant: str = ""
    ) -> CachedFeatures:
        """The cached entry for (file, recipe, variant), or `compute()` stored as it."""
        key = self.key(audio_path, recipe, variant)
        path = self.entry_path(key)
        cached = self._read(path, key)
        if cached is not None:
            return cached
        fresh = compute()
        self._write(path, key, fresh)
        return fresh

    def _read(self, path: Path, key: str) -> CachedFeatures | None:
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as entry:
                stored_key, stored_digest = str(entry["key"]), str(entry["digest"])
                features = np.asarray(entry["features"], dtype=np.float32)
                audio_seconds = float(entry["audio_seconds"])
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            log.warning("feature cache: %s is unreadable (%s); recomputing it", path, exc)
            return None
        if stored_key != key or stored_digest != _content_digest(features, audio_seconds) or features.ndim != 2:
            log.warning("feature cache: %s does not hold what its name says; recomputing it", path)
            return None
        return CachedFeatures(features, audio_seconds)

    def _write(self, path: Path, key: str, entry: CachedFeatures) -> None:
        features = np.ascontiguousarray(entry.features, dtype=np.float32)
        buffer = io.BytesIO()
        np.savez(
            buffer,
            features=features,
            audio_seconds=np.float64(entry.audio_seconds),
            key=np.array(key),
            digest=np.array(_content_digest(features, entry.audio_seconds)),
        )
        try:
            with atomic_output(path) as stream:
                stream.write(buffer.getvalue())
        except OSError as exc:
            if not self._write_failed:
                log.warning(
                    "feature cache: cannot write under %s (%s); features are computed without caching "
                    "(set %s to a writable folder, or to 'off')",
                    self.directory,
                    exc,
                    CACHE_ENV,
                )
            self._write_failed = True


def default_feature_cache() -> FeatureCache | None:
    """The cache `train` and `evaluate` share ($GESTURE_ROBOT_CACHE, or the user's cache folder); None if off."""
    base = user_cache_dir()
    return None if base is None else FeatureCache(base / "features")


def cached_features(
    audio_path: str | Path, recipe: "FeatureRecipe", compute: Callable[[], CachedFeatures], variant: str = ""
) -> CachedFeatures:
    """`compute()` through the default cache (or straight, where caching is off)."""
    cache = default_feature_cache()
    return compute() if cache is None else cache.features(audio_path, recipe, compute, variant)

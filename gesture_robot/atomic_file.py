"""Writing a file so that a crash or a kill never leaves half of it behind.

Models, training states, BVH files and session records are all written through `atomic_output`:
the bytes go to a temporary file in the same folder, are flushed to disk, and only then renamed
over the destination (a rename within one file system is atomic on POSIX).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_output(path: str | Path) -> Iterator[BinaryIO]:
    """A binary stream whose content replaces `path` only when the `with` block ends without error.

    The temporary file gets the mode an ordinary `open()` would give (mkstemp's is 0600), and
    is removed if the block raises, so no stray `.tmp` files pile up beside the destination.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_current_umask())
        with os.fdopen(fd, "wb") as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary_name, path)
    except BaseException:
        Path(temporary_name).unlink(missing_ok=True)
        raise

"""A settings file refused as the developers' guide asks: one line naming the file or key and the fix."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import pytest

from gesture_robot.errors import ConfigError


def refused_in_one_line(load: Callable[[Path], object], path: Path, text: str) -> ConfigError:
    """The error `load` gives for a file of `text` written at `path`: a `ConfigError` of one line
    (checked here), for the test to read its key and fix."""
    path.write_text(text)
    with pytest.raises(ConfigError) as error:
        load(path)
    assert "\n" not in str(error.value), error.value
    return error.value

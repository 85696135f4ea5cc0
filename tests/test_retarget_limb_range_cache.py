"""Limb-range calibrations kept on disk (retarget/limb_range_cache.py): a start reads the scales the walk
found before, never a stale entry for a changed robot, and a broken entry or cache folder costs only a
recalibration.

Each test points `GESTURE_ROBOT_CACHE` at its own folder and empties the process's in-memory
calibrations, so every Retargeter here calibrates or reads the disk as a fresh process would.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gesture_robot.description import load_robot
from gesture_robot.paths import CACHE_ENV
from gesture_robot.retarget import MAPPINGS, Retargeter, limb_range
from gesture_robot.retarget.limb_range_cache import SUBFOLDER
from gesture_robot.retarget.neutral import BEARINGS

REPO_ROOT = Path(__file__).resolve().parents[1]
ROBOT = "op3"
#: A joint of OP3's left arm, narrowed in a copy of its robot file (its range: the URDF's +-0.6 pi).
NARROWED_JOINT, NARROWED_MAX_RAD = "l_sho_roll", 0.9


def _mapping():
    """The shipped Trinity mapping with every limb reaching 1.2 rad every way: every scale is walked, many < 1."""
    mapping = MAPPINGS["trinity46"]
    assert mapping.neutral is not None and mapping.neutral.limbs
    limbs = tuple(replace(s, reach_rad=(1.2,) * BEARINGS) for s in mapping.neutral.limbs)
    return mapping.with_neutral(replace(mapping.neutral, limbs=limbs))


@pytest.fixture
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """This test's own cache folder, and no calibration kept in memory from before."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(limb_range, "_CALIBRATED", {})
    return tmp_path / "cache" / SUBFOLDER


def _scales(robot, monkeypatch: pytest.MonkeyPatch) -> dict[str, tuple[float, ...]]:
    """The scales a Retargeter for `robot` gets, as a fresh process would (nothing in memory)."""
    monkeypatch.setattr(limb_range, "_CALIBRATED", {})
    ranges = Retargeter(robot, _mapping()).limb_ranges
    assert ranges is not None
    return ranges.scales


def _fresh(robot, monkeypatch: pytest.MonkeyPatch) -> dict[str, tuple[float, ...]]:
    """The scales walked now, caching off."""
    with monkeypatch.context() as patch:
        patch.setenv(CACHE_ENV, "off")
        return _scales(robot, patch)


def _entries(cache_dir: Path) -> list[Path]:
    return sorted(cache_dir.glob("*.json"))


def test_a_cache_hit_gives_the_scales_a_fresh_calibration_finds(cache_dir: Path, monkeypatch) -> None:
    robot = load_robot(ROBOT)
    fresh = _fresh(robot, monkeypatch)
    assert not cache_dir.exists()
    first = _scales(robot, monkeypatch)
    (entry,) = _entries(cache_dir)
    assert first == fresh and min(min(s) for s in fresh.values()) < 0.9, fresh
    written = entry.stat().st_mtime_ns

    # Read back, not walked again: a walk now would fail.
    def no_walk(*_):
        raise AssertionError("calibrated again despite a cache entry")

    with monkeypatch.context() as patch:
        patch.setattr(limb_range, "_scales", no_walk)
        assert _scales(robot, patch) == fresh
    assert entry.stat().st_mtime_ns == written


def test_another_process_reads_the_entry_this_one_wrote(cache_dir: Path, monkeypatch) -> None:
    """The key (the compiled model's bytes among it) is the same in a fresh interpreter: a start there is a hit."""
    robot = load_robot(ROBOT)
    scales = _scales(robot, monkeypatch)
    (entry,) = _entries(cache_dir)
    written = entry.stat().st_mtime_ns
    script = (
        "import json, sys\n"
        "from gesture_robot.retarget import limb_range\n"
        "def no_walk(*_): sys.exit('calibrated again despite a cache entry')\n"
        "limb_range._scales = no_walk\n"
        "from tests.test_retarget_limb_range_cache import ROBOT, _mapping\n"
        "from gesture_robot.description import load_robot\n"
        "from gesture_robot.retarget import Retargeter\n"
        "print(json.dumps(Retargeter(load_robot(ROBOT), _mapping()).limb_ranges.scales))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", script], cwd=REPO_ROOT, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    read = {name: tuple(values) for name, values in json.loads(done.stdout).items()}
    assert read == scales and entry.stat().st_mtime_ns == written


def _narrowed_copy(tmp_path: Path) -> Path:
    """OP3's robot file copied to tmp_path with one arm joint's upper limit narrowed (model and limits: the shipped)."""
    text = (REPO_ROOT / "robots" / f"{ROBOT}.toml").read_text()
    header = f"[joints.{NARROWED_JOINT}]\n"
    assert header in text
    copy = tmp_path / f"{ROBOT}_narrowed.toml"
    copy.write_text(text.replace(header, f"{header}max_rad = {NARROWED_MAX_RAD}\n"))
    return copy


def test_a_changed_joint_limit_is_calibrated_anew_not_read_stale(cache_dir: Path, tmp_path: Path, monkeypatch) -> None:
    shipped = load_robot(ROBOT)
    before = _scales(shipped, monkeypatch)
    narrowed = load_robot(_narrowed_copy(tmp_path))
    assert narrowed.joint(NARROWED_JOINT).max_rad == NARROWED_MAX_RAD
    after = _scales(narrowed, monkeypatch)
    assert len(_entries(cache_dir)) == 2
    assert after == _fresh(narrowed, monkeypatch)
    assert after["left_upper"] != before["left_upper"], (before, after)
    # The shipped robot still reads its own entry.
    assert _scales(shipped, monkeypatch) == before


@pytest.mark.parametrize(
    "damage",
    [
        lambda text: text[: len(text) // 2],  # cut short, as a crash mid-write without the atomic rename would
        lambda text: "\0\1\2 not json",
        lambda text: text.replace("0.", "7."),  # scales out of 0..1
        lambda text: json.dumps({**json.loads(text), "key": "0" * 64}),  # another key's entry under this name
    ],
    ids=("truncated", "garbage", "out-of-range", "other-key"),
)
def test_a_corrupt_entry_is_recalibrated_with_one_warning_and_replaced(
    damage, cache_dir: Path, monkeypatch, caplog: pytest.LogCaptureFixture
) -> None:
    robot = load_robot(ROBOT)
    scales = _scales(robot, monkeypatch)
    (entry,) = _entries(cache_dir)
    whole = entry.read_text()
    entry.write_text(damage(whole))
    with caplog.at_level(logging.WARNING, logger="gesture_robot.retarget.limb_range_cache"):
        assert _scales(robot, monkeypatch) == scales
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1 and str(entry) in warnings[0] and "\n" not in warnings[0], warnings
    assert entry.read_text() == whole


def test_a_cache_folder_that_cannot_be_written_calibrates_in_memory(
    tmp_path: Path, monkeypatch, caplog: pytest.LogCaptureFixture
) -> None:
    """The cache path is a plain file (no folder can be made there, even for root): one warning, same scales."""
    blocked = tmp_path / "blocked"
    blocked.write_text("a file, not a folder\n")
    robot = load_robot(ROBOT)
    fresh = _fresh(robot, monkeypatch)
    monkeypatch.setenv(CACHE_ENV, str(blocked))
    with caplog.at_level(logging.WARNING, logger="gesture_robot.retarget.limb_range_cache"):
        assert _scales(robot, monkeypatch) == fresh
        assert _scales(robot, monkeypatch) == fresh
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1 and "cannot write" in warnings[0] and CACHE_ENV in warnings[0], warnings
    assert blocked.read_text() == "a file, not a folder\n"


def test_the_scales_survive_the_file_bit_for_bit(cache_dir: Path, monkeypatch) -> None:
    robot = load_robot(ROBOT)
    scales = _scales(robot, monkeypatch)
    (entry,) = _entries(cache_dir)
    stored = json.loads(entry.read_text())["scales"]
    for name, values in scales.items():
        assert np.array_equal(np.array(stored[name]), np.array(values))

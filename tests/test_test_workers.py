"""The suite's two workers (pytest-xdist, `addopts` in pyproject.toml) never let two tests share the
audio server at once: every test module that plays into or records from it (the PulseAudio null
sink, PortAudio's 'pulse' device) is in `conftest.SOUND_MODULES`, whose tests all run on one
worker, one after another; every other module is its own work unit (its module fixtures made once)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import SOUND_MODULES, worker_group

TESTS = Path(__file__).resolve().parent
#: What a module that uses the audio server says: the server or its 'pulse' device, its players and
#: recorders, or the daemon's device flag.
USES_SOUND = re.compile(r"pulse|paplay|parecord|pacat|--device", re.IGNORECASE)


def _modules_using_sound() -> set[str]:
    return {
        path.stem
        for path in TESTS.glob("test_*.py")
        if path.name != Path(__file__).name and USES_SOUND.search(path.read_text(encoding="utf-8"))
    }


def test_every_module_that_plays_or_records_is_in_the_sound_group() -> None:
    missing = _modules_using_sound() - SOUND_MODULES
    assert not missing, f"add {sorted(missing)} to SOUND_MODULES in tests/conftest.py"


def test_the_sound_group_names_only_modules_that_exist_and_use_sound() -> None:
    stale = SOUND_MODULES - _modules_using_sound()
    assert not stale, f"remove {sorted(stale)} from SOUND_MODULES in tests/conftest.py"


@pytest.mark.parametrize("module", sorted(SOUND_MODULES))
def test_sound_modules_share_one_work_unit(module: str) -> None:
    assert worker_group(module) == "sound"


def test_any_other_module_is_a_work_unit_of_its_own() -> None:
    others = {path.stem for path in TESTS.glob("test_*.py")} - SOUND_MODULES
    assert {worker_group(name) for name in others} == others


def test_this_run_groups_its_tests_as_conftest_says(request: pytest.FixtureRequest) -> None:
    """The hook marked this very test: the scheduler reads that mark."""
    mark = request.node.get_closest_marker("xdist_group")
    assert mark is not None and mark.args == ("test_test_workers",)

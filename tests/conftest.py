"""Shared fixtures: the authors' reference data (skipped where absent) and small real files."""

from __future__ import annotations

import gc
import os
import sys
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

#: Test modules that play into or record from the machine's one audio server (the null sink
#: `.ci/run` starts, or a module's own): under pytest-xdist they run on one worker, one at a time,
#: so no test hears another's sound. tests/test_test_workers.py finds every module that plays or
#: records and checks it is here.
SOUND_MODULES = frozenset(
    {
        "test_live_audio",
        "test_live_audio_delay",
        "test_live_band_guard",
        "test_say_parts",
        "test_sources_speak",
        "test_speak_during_live",
        "test_words_e2e",
        "test_words_render_bench",
    }
)


def worker_group(module_name: str) -> str:
    """The xdist work unit a test module's tests belong to: the sound group for `SOUND_MODULES`,
    else the module itself (its module-scoped fixtures, a daemon run or a fault sequence, are then
    made once, on one worker, as in a serial run)."""
    return "sound" if module_name in SOUND_MODULES else module_name


@pytest.hookimpl(tryfirst=True)  # before xdist reads the marks (its loadgroup scheduling)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        module = item.module.__name__ if item.module is not None else item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group(worker_group(module.rpartition(".")[2])))


REFERENCE_DIR = Path(
    os.environ.get("GESTURE_ROBOT_REFERENCE", REPO_ROOT.parent / "shared" / "reference" / "iva19_trinity")
)


@pytest.fixture(autouse=True, scope="session")
def _feature_cache_in_a_temporary_folder(tmp_path_factory: pytest.TempPathFactory):
    """Tests never write the user's ~/.cache; subprocesses inherit the variable."""
    saved = os.environ.get("GESTURE_ROBOT_CACHE")
    os.environ["GESTURE_ROBOT_CACHE"] = str(tmp_path_factory.mktemp("feature_cache"))
    yield
    if saved is None:
        os.environ.pop("GESTURE_ROBOT_CACHE", None)
    else:
        os.environ["GESTURE_ROBOT_CACHE"] = saved


@pytest.fixture(scope="session")
def iva19_dir() -> Path:
    """The authors' published model and golden outputs; tests that need it skip without it."""
    if not (REFERENCE_DIR / "Model_MFCC_Pros_Best.hdf5").exists():
        pytest.skip(f"reference data not found at {REFERENCE_DIR} (set GESTURE_ROBOT_REFERENCE to its folder)")
    return REFERENCE_DIR


@pytest.fixture(scope="session")
def iva19_model_path(iva19_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The authors' published model converted to our checkpoint format, once per session."""
    from gesture_robot.model.iva19 import import_iva19

    return import_iva19(iva19_dir).save(tmp_path_factory.mktemp("model") / "iva19.pt")


@pytest.fixture
def short_gil_slices():
    """For tests that run an emulator in the same process as a bus: hand the GIL over every
    0.1 ms instead of 5 ms, and run the test's own thread at a real-time priority (below the
    control loop's and the emulator's) where allowed, so no thread of this process is preempted
    by the machine's other work while it holds the GIL: the emulator then stamps a packet's
    arrival when it arrives."""
    from gesture_robot.runtime.scheduler import current_thread_policy, restore_thread_policy

    saved = sys.getswitchinterval()
    policy = current_thread_policy()
    sys.setswitchinterval(1e-4)
    gc.collect()
    gc.freeze()  # as the daemon does: a full collection stops every thread, the emulator's too
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(25))
    except (AttributeError, PermissionError, OSError):
        pass
    yield
    restore_thread_policy(policy)
    gc.unfreeze()
    sys.setswitchinterval(saved)


#: Four of alsa-utils' recorded voice prompts: human speech the published model never trained on.
ALSA_SPEECH = sorted(p for p in Path("/usr/share/sounds/alsa").glob("*.wav") if p.stem != "Noise")[:4]


@pytest.fixture(scope="session")
def published_speech_motion():
    """(T, 46, 3) float64 positions the published model makes for `ALSA_SPEECH`, its joint names and
    fps: the real-speech motion the retargeting tests build their skeletons' datasets from, made
    once (read-only: a test that changes it works on a copy)."""
    if not ALSA_SPEECH:
        pytest.skip("no recorded speech (alsa-utils' /usr/share/sounds/alsa)")
    from gesture_robot.audio import load_audio
    from gesture_robot.model import load_model

    model = load_model("iva19_trinity")
    positions = np.concatenate([model.generate(*load_audio(path)) for path in ALSA_SPEECH]).astype(np.float64)
    positions.flags.writeable = False
    return positions, tuple(model.joint_names), float(model.fps)


@pytest.fixture(scope="session")
def default_model():
    """The shipped default model (`load_model(None)`), loaded once for every test that only reads it."""
    from gesture_robot.model import load_model

    return load_model(None)

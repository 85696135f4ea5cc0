"""Bench area `reference`: the authors' own stack beside ours, with `bench --reference DIR`.

DIR is a checkout of the authors' IVA'19 demo (its model files: Model_MFCC_Pros_Best.hdf5,
DAE_checkpoints/) in an environment with TensorFlow, Keras, python_speech_features and
parselmouth: `DIR/.venv/bin/python` or `DIR/venv/bin/python` where one exists, else the
interpreter in $GESTURE_ROBOT_REFERENCE_PYTHON, else `python3`. Their stack never runs in this
process: `reference_driver.py` runs under that interpreter and answers in JSON (see its
docstring), so TensorFlow and gesture-robot need not share an environment. Their figures are
printed beside ours, on the same 20 s file in the same run, as ratios (theirs / ours: how many
times faster ours is): per window (one window, the published model, one analysis), offline
(features + model for 20 s) and start (a fresh process to its first pose). Where their stack
cannot run, one row says why and nothing else is measured.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gesture_robot.bench import BenchOptions, BenchRow

log = logging.getLogger(__name__)

AREA = "reference"
DRIVER = Path(__file__).with_name("reference_driver.py")
SKIP_EXIT = 3  # the driver's "cannot run here" (reference_driver.SKIP_EXIT)
PYTHON_VARIABLE = "GESTURE_ROBOT_REFERENCE_PYTHON"
REFERENCE_SAMPLE_RATE = 44100  # the rate the published model was trained at
TIMEOUT_S = 600.0


class ReferenceSkipped(Exception):
    """The authors' stack did not run; the message is the one-line reason."""


@dataclass(frozen=True)
class StackTimes:
    """One stack's figures on the same file: per window (median, ms), offline (s), start (s)."""

    per_window_ms: float
    offline_s: float
    start_s: float
    versions: str = ""


def reference_python(folder: Path) -> str:
    """The interpreter of the reference's own environment (see the module docstring)."""
    for candidate in (folder / ".venv" / "bin" / "python", folder / "venv" / "bin" / "python"):
        if candidate.exists():
            return str(candidate)
    return os.environ.get(PYTHON_VARIABLE, "python3")


def _call(python: str, driver: Path, folder: Path, mode: str, wav: Path, *extra: str) -> tuple[dict[str, Any], float]:
    """(the driver's JSON answer, the process's wall time); ReferenceSkipped where it did not answer."""
    began = time.perf_counter()
    try:
        done = subprocess.run(
            [python, str(driver), str(folder), mode, str(wav), *extra],
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
            cwd=folder,
            check=False,
        )
    except FileNotFoundError:
        raise ReferenceSkipped(f"no interpreter {python!r} for the reference (set {PYTHON_VARIABLE})") from None
    except subprocess.TimeoutExpired:
        raise ReferenceSkipped(f"the reference driver gave no answer within {TIMEOUT_S:g} s") from None
    wall_s = time.perf_counter() - began
    lines = done.stdout.strip().splitlines()
    try:
        answer = json.loads(lines[-1]) if lines else {}
    except json.JSONDecodeError:
        answer = {}
    if "skip" in answer:
        raise ReferenceSkipped(str(answer["skip"]))
    if done.returncode != 0 or not answer:
        why = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise ReferenceSkipped(f"the reference driver failed (exit {done.returncode}): {why}")
    return answer, wall_s


def reference_times(
    python: str, folder: Path, wav: Path, windows: int, starts: int, driver: Path = DRIVER
) -> StackTimes:
    """The authors' stack's figures on `wav` (start: median of `starts` fresh processes)."""
    starts_s = [_call(python, driver, folder, "first-pose", wav)[1] for _ in range(max(1, starts))]
    answer, _ = _call(python, driver, folder, "timings", wav, str(windows))
    try:
        versions = ", ".join(f"{k} {v}" for k, v in answer.get("versions", {}).items())
        return StackTimes(
            float(np.median(answer["per_window_ms"])), float(answer["offline_s"]), float(np.median(starts_s)), versions
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ReferenceSkipped(f"the reference driver's answer lacks a figure ({exc!r})") from None


def comparison_rows(ours: StackTimes, theirs: StackTimes) -> list[BenchRow]:
    """Their figure, ours, and theirs / ours, for each of per window, offline and start."""
    rows = []
    for label, unit, mine, their in (
        ("per window (median)", "ms", ours.per_window_ms, theirs.per_window_ms),
        ("offline 20 s, features + model", "s", ours.offline_s, theirs.offline_s),
        ("start to first pose, fresh process", "s", ours.start_s, theirs.start_s),
    ):
        rows += [
            BenchRow(AREA, f"{label}: authors' stack", their, unit, note=theirs.versions),
            BenchRow(AREA, f"{label}: ours", mine, unit),
            BenchRow(
                AREA,
                f"{label}: authors' / ours",
                their / mine if mine > 0 else float("nan"),
                "ratio",
                note="how many times faster ours is, same file, same run",
            ),
        ]
    return rows


def _our_times(wav_samples: np.ndarray, sample_rate: int, quick: bool) -> StackTimes:
    from gesture_robot.audio import extract_features
    from gesture_robot.bench.model import (
        FIRST_POSE_SCRIPT,
        PUBLISHED_MODEL_NAME,
        _fresh_process_seconds,
        _offline_seconds,
        _window_costs_ms,
    )
    from gesture_robot.model import load_model
    from gesture_robot.paths import shipped_models

    model = load_model(PUBLISHED_MODEL_NAME)
    samples = _at_rate(wav_samples, sample_rate, model.recipe.sample_rate)
    features = extract_features(samples, model.recipe.sample_rate, model.recipe)
    windows = 50 if quick else 200
    per_window = float(np.median(_window_costs_ms(model, features[: model.future_frames + windows])))
    offline, _ = _offline_seconds(model, samples, model.recipe.sample_rate, features, 1 if quick else 3)
    with tempfile.TemporaryDirectory() as folder:
        samples_path = Path(folder) / "speech.npy"
        np.save(samples_path, samples[: 3 * model.recipe.sample_rate])
        start = _fresh_process_seconds(
            FIRST_POSE_SCRIPT, shipped_models()[PUBLISHED_MODEL_NAME], samples_path, 1 if quick else 3
        )
    return StackTimes(per_window, offline, start)


def _at_rate(samples: np.ndarray, rate: int, wanted: int) -> np.ndarray:
    from gesture_robot.audio.resample import resample

    return samples if rate == wanted else resample(samples, rate, wanted).astype(np.float32)


def run(options: BenchOptions) -> list[BenchRow]:
    if options.reference is None:
        return []
    import soundfile

    from gesture_robot.bench.features import voice_like

    folder = Path(options.reference).resolve()
    samples = voice_like(20.0, REFERENCE_SAMPLE_RATE)
    with tempfile.TemporaryDirectory() as tmp:
        wav = Path(tmp) / "speech.wav"
        soundfile.write(wav, samples, REFERENCE_SAMPLE_RATE, subtype="PCM_16")  # their reader wants int16
        try:
            theirs = reference_times(
                reference_python(folder), folder, wav, 50 if options.quick else 200, 1 if options.quick else 3
            )
        except ReferenceSkipped as exc:
            log.warning("bench --reference %s: skipped: %s", folder, exc)
            return [BenchRow(AREA, "authors' stack", float("nan"), "", note=f"skipped: {exc}")]
    return comparison_rows(_our_times(samples, REFERENCE_SAMPLE_RATE, options.quick), theirs)

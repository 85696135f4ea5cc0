"""Motion data speed: BVH parsing, forward kinematics, resampling and the synthetic corpus.

Goal: loading the paper's 200,000-frame corpus must not be the bottleneck of training,
i.e. take well under the minute one SpeechE epoch may take. The figures are measured on a
Trinity-skeleton BVH (46 joints, 141 channels, 60 fps) written for the bench, and the
200,000-frame load time is extrapolated from the measured rates.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any, Callable, TypeVar

import numpy as np

from gesture_robot.bench import BenchOptions, BenchRow, Goal
from gesture_robot.motion.bvh import BvhFile, parse_bvh
from gesture_robot.motion.bvh_write import write_bvh
from gesture_robot.motion.resample import resample_positions
from gesture_robot.motion.synth_corpus import write_corpus
from gesture_robot.motion.trinity_skeleton import trinity_joints

AREA = "motion"
PAPER_CORPUS_FRAMES = 200_000  # ~206,000 frames at 20 fps in the paper (Sec. 4.1)
SOURCE_FPS = 60.0
T = TypeVar("T")


def _timed(function: Callable[..., T], *args: Any) -> tuple[T, float]:
    """(result, wall seconds) of one call."""
    start = time.perf_counter()
    result = function(*args)
    return result, time.perf_counter() - start


def _bvh_rows(n_frames: int, folder: Path) -> list[BenchRow]:
    joints = trinity_joints()
    n_channels = sum(len(j.channels) for j in joints)
    frames = np.random.default_rng(0).uniform(-40.0, 40.0, (n_frames, n_channels))
    path = write_bvh(folder / "bench.bvh", BvhFile(joints=joints, frames=frames, frame_time_s=1.0 / SOURCE_FPS))
    bvh, parse_s = _timed(parse_bvh, path)
    positions, fk_s = _timed(bvh.global_positions)
    _, resample_s = _timed(resample_positions, positions, SOURCE_FPS, 20.0)
    load_200k_s = (parse_s + fk_s + resample_s) * PAPER_CORPUS_FRAMES / n_frames
    note = f"{n_frames} frames, 46 joints"
    return [
        BenchRow(AREA, "BVH parse", n_frames / parse_s, "frames/s", note=note),
        BenchRow(AREA, "forward kinematics (vectorised)", n_frames / fk_s, "frames/s", note=note),
        BenchRow(AREA, "resample 60 -> 20 fps (cubic)", n_frames / resample_s, "frames/s", note=note),
        BenchRow.judged(
            AREA,
            "load 200k-frame corpus (parse+FK+resample)",
            load_200k_s,
            "s",
            Goal(60, "s"),
            note="extrapolated from the rates above",
        ),
    ]


def _corpus_row(takes: int, seconds_per_take: float, folder: Path) -> BenchRow:
    _, elapsed_s = _timed(
        lambda: write_corpus(folder / "corpus", takes=takes, seconds=seconds_per_take, seed=0, progress=False)
    )
    return BenchRow(
        AREA,
        "synth-corpus generation",
        takes * seconds_per_take / elapsed_s,
        "x real time",
        note=f"WAV + 60 fps BVH, default voice; {takes} x {seconds_per_take:g} s",
    )


def run(options: BenchOptions) -> list[BenchRow]:
    n_frames = 3_000 if options.quick else 20_000
    with tempfile.TemporaryDirectory(prefix="gesture-robot-bench-motion-") as tmp:
        folder = Path(tmp)
        # Quick: one take of the shortest length a take may have (one phrase and its pauses).
        corpus = _corpus_row(1, 4.0, folder) if options.quick else _corpus_row(2, 10.0, folder)
        return _bvh_rows(n_frames, folder) + [corpus]

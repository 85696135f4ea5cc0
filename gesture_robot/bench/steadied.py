"""Steadied inference (`gesture_robot.model.steadied`): cost and steadiness for each phase count K.

On the shipped `iva19_trinity` model (the recipe that needs it), for K in `PHASE_COUNTS`:
- cost: the streaming path (K shifted MFCC extractors + K pose streamers + one shared Praat
  prosody stream) per pose, on 50 ms blocks of 44.1 kHz audio: mean CPU time over the stream
  (Praat's segments included) and the 95th percentile of the wall time per block, on one BLAS
  thread as the model process runs (with OpenBLAS on both cores of a busy machine, its threads
  spin waiting for each other: K=8 cost 32-51 ms of CPU per pose instead of 7);
- self-agreement: median over joint coordinates of the correlation between the motion for a
  signal and for the same signal delayed by 0.5, 1, 2.3, 5, 10 and 25 ms (sub-frame delays; 2.3 ms
  is 100 samples at 44.1 kHz), each and their minimum, with the goal >= 0.95 at every delay; 1
  would be a model that does not care where within a frame the audio starts;
- acceleration and jerk: `model.metrics` (per-frame differences, cm/frame², cm/frame³), as
  `evaluate` reports them; the paper's ground truth jerk on Trinity is 0.54.
The signal is recorded human speech where the machine has it (alsa-utils' voice prompts, 48 kHz,
resampled to 44.1 kHz: full band), else the bench's voice-like test signal (harmonic syllables,
pauses, a little noise); the note says which.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gesture_robot.bench import BenchOptions, BenchRow, Goal
from gesture_robot.bench.features import voice_like

if TYPE_CHECKING:
    from gesture_robot.model.protocol import PoseModel

log = logging.getLogger(__name__)

AREA = "steadied"
MODEL_NAME = "iva19_trinity"
SAMPLE_RATE = 44100
#: K = 6 too, the count below 8 nearest the goal (recipes.IVA19_ANALYSIS_PHASES' table): K is chosen from these rows.
PHASE_COUNTS = (1, 2, 4, 6, 8)
#: The published model steadied over its recipe's phases, per pose (issue 22).
STEADIED_GOAL_MS = 2.0
#: Sub-frame delays of the audio the motion should not depend on (the frame is 50 ms).
DELAYS_SECONDS = (0.0005, 0.001, 0.0023, 0.005, 0.010, 0.025)
QUICK_DELAYS_SECONDS = (0.0023, 0.010)
AGREEMENT_GOAL = 0.95
BLOCK_SECONDS = 0.05
#: Audio a throwaway stream takes before the timed one: past the first Praat segment (1.5 s).
WARM_UP_SECONDS = 2.0
#: Recorded human speech a Debian machine with alsa-utils has (a voice saying "front left", ...).
RECORDED_SPEECH = Path("/usr/share/sounds/alsa")


def recorded_speech(sample_rate: int) -> np.ndarray | None:
    """alsa-utils' voice prompts joined with 0.3 s pauses, at `sample_rate`; None where absent."""
    from gesture_robot.audio import load_audio

    files = sorted(p for p in RECORDED_SPEECH.glob("*.wav") if p.stem != "Noise")
    if not files:
        return None
    parts: list[np.ndarray] = []
    for path in files:
        samples, _ = load_audio(path, sample_rate)
        parts += [samples, np.zeros(int(0.3 * sample_rate), np.float32)]
    return np.concatenate(parts)


def median_correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Median over coordinates of the Pearson correlation of two (T, J, 3) motions."""
    a = a.reshape(a.shape[0], -1).astype(np.float64)
    b = b.reshape(b.shape[0], -1).astype(np.float64)
    a, b = a - a.mean(axis=0), b - b.mean(axis=0)
    return float(np.median((a * b).sum(axis=0) / np.sqrt((a * a).sum(axis=0) * (b * b).sum(axis=0) + 1e-12)))


def delayed(samples: np.ndarray, delay_seconds: float, sample_rate: int) -> np.ndarray:
    delay = int(round(delay_seconds * sample_rate))
    return np.concatenate([np.zeros(delay, samples.dtype), samples])[: samples.size]


def stream_costs_ms(model: PoseModel, samples: np.ndarray, phases: int) -> tuple[float, np.ndarray]:
    """(mean CPU ms per pose over the whole stream, wall ms of each 50 ms block push that completed poses).

    The mean counts every block (Praat runs in one block per segment); CPU time, so that other
    jobs on a shared machine do not inflate it. A throwaway stream first takes `WARM_UP_SECONDS`
    (the first K measured paid for importing Praat: K=1 cost more than K=2).
    """
    from gesture_robot.model.steadied import SteadiedPoseStream

    block = int(BLOCK_SECONDS * SAMPLE_RATE)
    warm = SteadiedPoseStream(model, SAMPLE_RATE, phases)  # imports (Praat's at its first segment) not counted
    for begin in range(0, min(samples.size, int(WARM_UP_SECONDS * SAMPLE_RATE)), block):
        warm.push(samples[begin : begin + block])
    stream = SteadiedPoseStream(model, SAMPLE_RATE, phases)
    costs, n_poses = [], 0
    cpu_started = time.process_time()
    for begin in range(0, samples.size, block):
        started = time.perf_counter()
        _, poses = stream.push(samples[begin : begin + block])
        n_poses += poses.shape[0]
        if poses.shape[0]:
            costs.append((time.perf_counter() - started) * 1000.0 / poses.shape[0])
    return (time.process_time() - cpu_started) * 1000.0 / max(n_poses, 1), np.array(costs)


def run(options: BenchOptions) -> list[BenchRow]:
    from gesture_robot.blas import use_threads
    from gesture_robot.model import load_model
    from gesture_robot.model.metrics import average_acceleration, average_jerk
    from gesture_robot.model.steadied import steadied_positions

    use_threads(1)  # as the model process computes (gesture_robot/blas.py), also under --only steadied
    model = load_model(MODEL_NAME)
    speech = recorded_speech(SAMPLE_RATE)
    if speech is not None:
        samples = speech[: int(4.0 * SAMPLE_RATE)] if options.quick else speech
        kind = "recorded human speech (alsa-utils' prompts)"
    else:
        samples = voice_like(4.0 if options.quick else 12.0, SAMPLE_RATE)
        kind = "voice-like signal"
    delays = QUICK_DELAYS_SECONDS if options.quick else DELAYS_SECONDS
    rows: list[BenchRow] = []
    recipe_phases = int(model.recipe.analysis_phases)  # what the published model steadies over
    for phases in (recipe_phases,) if options.quick else PHASE_COUNTS:
        mean_cpu_ms, costs = stream_costs_ms(model, samples, phases)
        goal = Goal(STEADIED_GOAL_MS, "ms") if phases == recipe_phases else None
        positions = steadied_positions(model, samples, SAMPLE_RATE, phases)
        agreements = [
            median_correlation(
                positions, steadied_positions(model, delayed(samples, delay, SAMPLE_RATE), SAMPLE_RATE, phases)
            )
            for delay in delays
        ]
        label = f"K={phases}"
        note = f"{MODEL_NAME}, {samples.size / SAMPLE_RATE:.1f} s of {kind} at 44.1 kHz"
        rows += [
            BenchRow.judged(
                AREA,
                f"{label}: streaming cost per pose, mean CPU",
                mean_cpu_ms,
                "ms",
                goal,
                note=f"{phases} x (MFCC + model) + one Praat prosody, 50 ms blocks; {note}",
            ),
            BenchRow(
                AREA,
                f"{label}: streaming cost per pose, 95th percentile wall",
                float(np.percentile(costs, 95)),
                "ms",
                note="per 50 ms block that completed a pose",
            ),
            *(
                BenchRow(
                    AREA,
                    f"{label}: self-agreement under a {delay * 1000:g} ms delay",
                    agreement,
                    "r",
                    note="median correlation of the motion with that for the audio delayed",
                )
                for delay, agreement in zip(delays, agreements)
            ),
            BenchRow.judged(
                AREA,
                f"{label}: self-agreement, worst of {len(delays)} delays",
                min(agreements),
                "r",
                Goal(AGREEMENT_GOAL, at_least=True),
                note=f"delays {', '.join(f'{d * 1000:g}' for d in delays)} ms; {note}",
            ),
            BenchRow(AREA, f"{label}: acceleration", average_acceleration(positions), "cm/frame²", note=note),
            BenchRow(
                AREA,
                f"{label}: jerk",
                average_jerk(positions),
                "cm/frame³",
                note="paper's ground truth on Trinity: 0.54",
            ),
        ]
        log.info("steadied K=%d measured", phases)
    return rows

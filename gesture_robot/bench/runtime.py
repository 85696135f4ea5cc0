"""Bench area `runtime`: the live daemon on the simulated robot, in real time, while the model runs.

Figures: control-loop jitter p50/p99/max and deadline misses at the configured control rate
(goal p99 <= 2 ms, misses < 0.1 %); pose latency p50/p99, from the capture of the newest audio a
pose depends on to the first bus write it moves, beyond the model's lookahead (goal p99 <= 12 ms
at 100 Hz: features + model + pipe + the wait for a cycle + write), with each stage's share in
its note (`latency.POSE_LATENCY_PARTS`: where a tail comes from); write staleness p50/p99, the
age of the newest audio behind each write, which adds up to one model frame period on top and is
kept as a secondary figure (see `gesture_robot.runtime.latency`); CPU use of the daemon and its
model process while live (goal <= 20 % of one core). 30 s (quick: 3 s) of speech with pauses
from a file played in real time, exactly as a microphone would deliver it, and in the full run
15 s more with the control cycles not aligned with the poses' arrivals (what the alignment
removes); with `options.port`, the bus on that port instead of MuJoCo. The aligned run on MuJoCo
is left in `options.shared` (`LIVE_RUN_KEY`): a quick run's console area takes it as its run with
the page closed.
"""

from __future__ import annotations

import functools
import logging
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import soundfile

from gesture_robot.audio import load_audio
from gesture_robot.bench import BenchOptions, BenchRow, Goal
from gesture_robot.runtime.latency import StatsSnapshot

if TYPE_CHECKING:
    from gesture_robot.runtime.daemon import Daemon

log = logging.getLogger(__name__)

AREA = "runtime"
#: Goals (issue 22): a pose out in the cycle it arrives, cycles aligned with the arrivals (features +
#: model + pipe + write, 2-5 ms measured, with room for a loaded machine); a fifth of a core live.
POSE_LATENCY_P99_GOAL = Goal(12.0, "ms")
CPU_GOAL = Goal(20.0, "%")
#: The control loop's own goals (the console's bench measures the same loop with a browser open).
JITTER_P99_GOAL = Goal(2.0, "ms")
MISSES_GOAL = Goal(0.1, "%", strict=True)
#: 30 s gives ~600 poses and 3,000 cycles at 100 Hz: p99s that moved less than a run-to-run spread
#: against 40 s (2026-12-22); the unaligned run is the comparison, half as long.
QUICK_SECONDS, FULL_SECONDS, UNALIGNED_SECONDS = 3.0, 30.0, 15.0
#: `BenchOptions.shared` key of the aligned run on MuJoCo with no client (a `LiveRun`): a quick
#: run's console area takes it as its "page closed" run.
LIVE_RUN_KEY = "runtime: live run on MuJoCo, no client"
SENTENCES = (
    "When I talk about the robot, I move my hands to show the size of things.",
    "This one was big, and that one was very small.",
    "Then we went over there, and came back again the next day.",
)


def speech_with_pauses(duration_s: float, path: Path, sample_rate: int = 16000) -> Path:
    """A WAV of espeak-ng sentences separated by 1.5 s pauses, `duration_s` long (a plain
    voice-like tone sequence where espeak-ng is missing)."""
    one_round = _sentences_with_pauses(sample_rate)
    repeats = int(np.ceil(duration_s * sample_rate / one_round.size))
    soundfile.write(path, np.tile(one_round, repeats)[: int(duration_s * sample_rate)], sample_rate)
    return path


@functools.lru_cache(maxsize=2)
def _sentences_with_pauses(sample_rate: int) -> np.ndarray:
    """The sentences once, each followed by its pause: synthesised once per bench run, as the
    runtime and console areas both play them."""
    pieces: list[np.ndarray] = []
    pause = np.zeros(int(1.5 * sample_rate), dtype=np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        for i, sentence in enumerate(SENTENCES):
            if shutil.which("espeak-ng"):
                wav = Path(tmp) / f"{i}.wav"
                subprocess.run(["espeak-ng", "-w", str(wav), sentence], check=True, capture_output=True)
                samples, _ = load_audio(wav, sample_rate)
            else:
                t = np.arange(int(2.5 * sample_rate)) / sample_rate
                pitch = 140 + 30 * np.sin(2 * np.pi * 0.7 * t)
                samples = (
                    0.3
                    * np.sin(2 * np.pi * np.cumsum(pitch) / sample_rate)
                    * (0.5 + 0.5 * np.sin(2 * np.pi * 3 * t) ** 2)
                ).astype(np.float32)
            pieces += [samples, pause]
    one_round = np.concatenate(pieces)
    one_round.flags.writeable = False
    return one_round


@dataclass(frozen=True)
class LiveRun:
    """What a live run measured: its stats at the stop, the CPU fraction of the daemon and its
    model process while live, and how many seconds it ran live."""

    snapshot: StatsSnapshot
    cpu_fraction: float
    seconds: float


def _row(figure: str, value: float, unit: str, goal: Goal | None = None, note: str = "") -> BenchRow:
    return BenchRow.judged(AREA, figure, float(value), unit, goal, note)


def _live(options: BenchOptions, duration_s: float, align: bool) -> tuple[Daemon, int]:
    """A live daemon run of `duration_s` on a speech file: (the daemon after it stopped, exit status)."""
    from gesture_robot.config import load_config
    from gesture_robot.runtime.daemon import Daemon
    from gesture_robot.runtime.daemon_options import DaemonOptions

    with tempfile.TemporaryDirectory() as tmp:
        wav = speech_with_pauses(duration_s + 3.0, Path(tmp) / "speech.wav")
        robot = "nao_sim"
        if options.port:  # a real bus: the robot file given, or the shipped Dynamixel one
            robot = options.robot if options.robot != "nao_sim" else "nao_dynamixel"
        config = load_config(
            overrides={
                "robot.file": robot,
                "audio.source": str(wav),
                "api.port": 0,
                "control.rate_hz": 1.0 / options.control_period_s,
                "control.align_to_poses": align,
            }
        )
        daemon_options = DaemonOptions(
            config=config,
            sim=options.port is None,
            port=options.port,
            duration_s=duration_s,
            viewer=False,
            record_path=Path(tmp) / "bench.npz",
        )
        daemon = Daemon(daemon_options)
        status = daemon.run()
    return daemon, status


def _by_stage(parts_ms: dict[str, float]) -> str:
    return ", ".join(f"{part} {ms:.1f}" for part, ms in parts_ms.items()) + " ms"


def run(options: BenchOptions) -> list[BenchRow]:
    from gesture_robot.runtime.daemon_parts import built

    duration_s = QUICK_SECONDS if options.quick else FULL_SECONDS
    daemon, status = _live(options, duration_s, align=True)
    snap = built(daemon.stats, "stats").snapshot()
    bus = "MuJoCo" if options.port is None else options.port
    note = f"{duration_s:.0f} s live, {1.0 / options.control_period_s:g} Hz, {bus}, model running" + (
        "" if status == 0 else f"; exit {status}"
    )
    cpu_percent = 100.0 * daemon.live_cpu_fraction
    if options.port is None and status == 0:
        options.shared[LIVE_RUN_KEY] = LiveRun(snap, daemon.live_cpu_fraction, duration_s)
    rows = [
        _row("control jitter p50", snap.jitter_p50_ms, "ms", note=note),
        _row("control jitter p99", snap.jitter_p99_ms, "ms", JITTER_P99_GOAL),
        _row("control jitter max", snap.jitter_max_ms, "ms"),
        _row(
            "deadline misses",
            100.0 * snap.miss_fraction,
            "%",
            MISSES_GOAL,
            note=f"{snap.missed_deadlines} of {snap.cycles + snap.missed_deadlines}",
        ),
        _row(
            "pose latency p50",
            snap.pose_latency_p50_ms,
            "ms",
            note=f"newest audio captured -> first write it moves; beyond the lookahead ({snap.lookahead_ms:.0f} ms); "
            f"cycles aligned with pose arrivals; by stage: {_by_stage(snap.pose_latency_parts_p50_ms)}",
        ),
        _row(
            "pose latency p99",
            snap.pose_latency_p99_ms,
            "ms",
            POSE_LATENCY_P99_GOAL,
            note=f"each stage's own p99: {_by_stage(snap.pose_latency_parts_p99_ms)}; "
            f"{snap.superseded_poses} poses superseded (came late together)",
        ),
        _row(
            "write staleness p50",
            snap.write_staleness_p50_ms,
            "ms",
            note="age of the newest audio behind each write: pose latency + up to one frame period",
        ),
        _row("write staleness p99", snap.write_staleness_p99_ms, "ms"),
        _row(
            "CPU while live",
            cpu_percent,
            "% of one core",
            CPU_GOAL,
            note="the daemon and its model process, all threads, from start of live running to stop",
        ),
    ]
    if not options.quick:  # the same without the alignment: what it removes
        unaligned, _ = _live(options, UNALIGNED_SECONDS, align=False)
        other = built(unaligned.stats, "stats").snapshot()
        rows += [
            _row(
                "pose latency p50, cycles not aligned",
                other.pose_latency_p50_ms,
                "ms",
                note=f"{UNALIGNED_SECONDS:.0f} s live, [control] align_to_poses = false; "
                f"by stage: {_by_stage(other.pose_latency_parts_p50_ms)}",
            ),
            _row(
                "pose latency p99, cycles not aligned",
                other.pose_latency_p99_ms,
                "ms",
                note=f"each stage's own p99: {_by_stage(other.pose_latency_parts_p99_ms)}",
            ),
        ]
    return rows

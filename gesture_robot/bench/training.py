"""Training speed: DAE and SpeechE throughput on this machine, and one paper-sized SpeechE epoch.

Measured with the real training step (both batch layouts of `gesture-robot train`: independent
windows, and `--chunk-frames 32` runs of frames) (`train_one_epoch`: window gathering, forward, backward,
Adam) on random data of the paper's shapes: 46 joints (the Trinity skeleton, 138 pose values),
30 speech features (MFCC + prosody), 61-frame windows (30 past + 30 future), a DAE bottleneck
of 117 (the paper's 325 of 384, `default_bottleneck`), batch 128 for the DAE and 2048 for SpeechE.
The paper's corpus has about 206,000 training frames at 20 fps
(Kucherenko et al. 2019, Sec. 4.1: 171 minutes); the goal is one SpeechE epoch under a minute.

The recurrence rows compare SpeechE's GRU, forward and backward over a training batch, with
the matrix products it is made of run alone: per step the recurrent product (rows x units) @
(units x 3 units), its input gradient and its weight gradient, at the same shapes. Their
ratio (= achieved FLOP/s in the recurrence / torch's GEMM FLOP/s, the FLOPs being equal) says
how much of the recurrence's time is arithmetic rather than element-wise work and overhead;
the goal is >= 0.5 for both `--preset`s. Both are timed alternately, best of `repeats`,
by this thread's CPU time when torch runs on one thread (`_recurrence_clock`), because this
machine is shared.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from torch import nn

from gesture_robot.bench import BenchOptions, BenchRow, Goal
from gesture_robot.model.autoencoder import (
    MotionAutoencoder,
    MotionAutoencoderConfig,
    PoseNormalisation,
    default_bottleneck,
)
from gesture_robot.model.chunked import ChunkedSpeechEncoder
from gesture_robot.model.gru_cells import GRU_CELLS
from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig, WindowRecurrence
from gesture_robot.model.train_data import ChunkSource, WindowSource
from gesture_robot.model.train_loop import BatchSource, StageSettings, TensorSource, setup_distributed, train_one_epoch
from gesture_robot.model.train_options import PRESETS

log = logging.getLogger(__name__)

AREA = "training"
PAPER_CORPUS_FRAMES = 206_000
N_POSE_VALUES = 138
N_FEATURES = 30
#: The DAE's bottleneck for 138 pose values at the paper's ratio (325 of 384): a bottleneck as wide
#: as the input would be a training error (`TrainOptions.resolved_bottleneck`).
BOTTLENECK = default_bottleneck(N_POSE_VALUES)


def _mse(network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
    inputs, targets = batch
    return nn.functional.mse_loss(network(inputs), targets)


def _frames_per_second(network: nn.Module, source: BatchSource, batch_size: int, repeats: int) -> float:
    """Items per second, best of `repeats` epochs over `source` after one warm-up epoch."""
    context = setup_distributed("cpu")
    optimizer = torch.optim.Adam(network.parameters(), lr=1e-3)
    settings = StageSettings("bench", epochs=1, batch_size=batch_size)
    best = float("inf")
    for epoch in range(repeats + 1):
        started = time.perf_counter()
        train_one_epoch(network, optimizer, _mse, source, settings, epoch + 1, context, progress=False)
        if epoch > 0 or repeats == 0:
            best = min(best, time.perf_counter() - started)
    return len(source) / best


def dae_throughput(n_frames: int, repeats: int) -> float:
    torch.manual_seed(0)
    poses = torch.rand(n_frames, N_POSE_VALUES) * 2 - 1
    config = MotionAutoencoderConfig(n_pose_values=N_POSE_VALUES, representation_size=BOTTLENECK)
    autoencoder = MotionAutoencoder(config, PoseNormalisation(np.zeros(N_POSE_VALUES), np.ones(N_POSE_VALUES)))
    network = nn.Sequential(autoencoder.motion_e, autoencoder.motion_d)
    return _frames_per_second(network, TensorSource(poses, poses), 128, repeats)


def speech_throughput(
    n_frames: int, past_frames: int, future_frames: int, repeats: int, batch_frames: int = 2048, chunk_frames: int = 1
) -> float:
    """SpeechE (the paper's sizes) on one take of `n_frames` random feature frames."""
    torch.manual_seed(0)
    features = [np.random.default_rng(0).normal(size=(n_frames, N_FEATURES)).astype(np.float32)]
    targets, pad = torch.randn(n_frames, BOTTLENECK), np.zeros(N_FEATURES, dtype=np.float32)
    encoder = SpeechEncoder(SpeechEncoderConfig(n_features=N_FEATURES, output_size=BOTTLENECK))
    windows = WindowSource(features, targets, past_frames, future_frames, pad)
    if chunk_frames > 1:
        chunks = ChunkSource(windows, chunk_frames)
        network: nn.Module = ChunkedSpeechEncoder(encoder, past_frames + 1 + future_frames)
        return _frames_per_second(network, chunks, max(1, batch_frames // chunk_frames), repeats) * chunk_frames
    return _frames_per_second(encoder, windows, batch_frames, repeats)


def _recurrence_clock() -> tuple[Callable[[], float], str]:
    """This thread's CPU time when torch computes on it alone (one thread), else wall time.

    On a shared machine other processes' time slices then count on neither side of the ratio
    (they still evict caches); with several torch threads the work is spread over threads whose
    CPU time this thread's clock does not see.
    """
    if torch.get_num_threads() == 1:
        return time.thread_time, "thread CPU time"
    return time.perf_counter, "wall time"


def recurrence_gemm_ratio(
    units: int, flavour: str, windows: int, window_frames: int, chunk_frames: int, repeats: int
) -> float:
    """GEMM-only time / recurrence time (forward + backward), one training batch of `windows` windows.

    The batch is laid out as `--chunk-frames` trains it: windows // chunk_frames chunks of
    `chunk_frames` overlapping windows each.
    """
    generator = torch.Generator().manual_seed(0)
    cell = GRU_CELLS[flavour]
    chunks = max(1, windows // chunk_frames)
    rows = chunks * chunk_frames
    projected = torch.randn(
        chunks, chunk_frames + window_frames - 1, 3 * units, generator=generator, requires_grad=True
    )
    recurrent = (torch.randn(units, 3 * units, generator=generator) / units**0.5).requires_grad_()
    bias = torch.zeros(3 * units, requires_grad=True) if flavour == "torch" else None
    weights = torch.randn(chunks, chunk_frames, units, generator=generator)
    state, grad_gates = torch.randn(rows, units, generator=generator), torch.randn(rows, 3 * units, generator=generator)
    matrix = recurrent.detach().clone()

    def gemms_alone() -> None:
        for _ in range(window_frames):
            state @ matrix  # forward
            grad_gates @ matrix.T  # gradient of the state
            state.T @ grad_gates  # gradient of the weights

    def recurrence() -> None:
        last = WindowRecurrence.apply(projected, recurrent, bias, cell, window_frames)
        (last * weights).sum().backward()

    clock = _recurrence_clock()[0]
    best_gemm = best_recurrence = float("inf")
    for _ in range(max(1, repeats) + 1):  # the first round warms up and counts too
        started = clock()
        gemms_alone()
        best_gemm = min(best_gemm, clock() - started)
        started = clock()
        recurrence()
        best_recurrence = min(best_recurrence, clock() - started)
    return best_gemm / best_recurrence


def recurrence_rows(windows: int, repeats: int, note: str) -> list[BenchRow]:
    """One row per `--preset` (its GRU, the torch cell `train` uses) and the published model's Keras cell."""
    cases = [
        (f"--preset {name}: GRU {preset.gru_units}, torch cell", preset.gru_units, "torch")
        for name, preset in PRESETS.items()
    ]
    cases.append(
        (
            f"published model's Keras cell, GRU {PRESETS['published'].gru_units}",
            PRESETS["published"].gru_units,
            "keras_reset_before",
        )
    )
    rows = []
    for label, units, flavour in cases:
        ratio = recurrence_gemm_ratio(units, flavour, windows, 61, 32, repeats)
        rows.append(
            BenchRow.judged(
                AREA,
                f"SpeechE recurrence FLOP/s / GEMM FLOP/s ({label})",
                ratio,
                "ratio",
                Goal(0.5, at_least=True),
                note=f"{note}; {windows} windows of 61 frames, 32-frame chunks, forward + backward, "
                f"best of {max(1, repeats) + 1} by {_recurrence_clock()[1]}",
            )
        )
    return rows


@dataclass(frozen=True)
class CorpusSizes:
    """How much each figure trains on. Throughputs are per frame, so a corpus far smaller than the
    paper's gives the same figure; the 206,000-frame epochs are scaled from it per frame (each row
    says from how many). `repeats` 0: one epoch, counted with its first-call set-up (quick)."""

    dae_frames: int
    speech_frames: int  # independent 61-frame windows (batch `speech_batch`)
    chunk_frames: int  # --chunk-frames 32 batches (paper's and live model's windows)
    speech_batch: int
    recurrence_windows: int
    repeats: int


#: Full: independent windows on a corpus of 1,024 (one batch, half the paper's 2,048: CPU per frame
#: 310 / 323 against 302 / 321 frames per CPU second for 2,048, two runs each at load 7-10 on
#: 2026-12-22), each figure scaled per frame to the paper's 206,000; best of one epoch after a
#: warm-up epoch.
FULL_SIZES = CorpusSizes(
    dae_frames=6_400, speech_frames=1_024, chunk_frames=4_096, speech_batch=1024, recurrence_windows=512, repeats=1
)
#: Quick: about three seconds of CPU; batches of 128 windows, one epoch with its set-up.
QUICK_SIZES = CorpusSizes(
    dae_frames=640, speech_frames=128, chunk_frames=256, speech_batch=128, recurrence_windows=64, repeats=0
)


def measure(sizes: CorpusSizes) -> list[BenchRow]:
    """The rows, from epochs over `sizes`' frames (best of `sizes.repeats` after a warm-up)."""
    threads = torch.get_num_threads()
    note = f"CPU, {threads} torch threads"
    repeats, batch = sizes.repeats, sizes.speech_batch
    dae = dae_throughput(sizes.dae_frames, repeats)
    paper = speech_throughput(sizes.speech_frames, 30, 30, repeats, batch)
    chunked = speech_throughput(sizes.chunk_frames, 30, 30, repeats, batch, chunk_frames=32)
    live = speech_throughput(sizes.chunk_frames, 10, 10, repeats, batch, chunk_frames=32)
    how = "one epoch incl. set-up" if repeats == 0 else f"best of {repeats} epochs after a warm-up"
    rows = [
        BenchRow(
            AREA,
            f"DAE training throughput ({N_POSE_VALUES} -> {BOTTLENECK}, batch 128)",
            dae,
            "frames/s",
            note=f"{note}; {sizes.dae_frames} frames, {how}",
        ),
        BenchRow(
            AREA,
            "SpeechE training throughput (61-frame windows)",
            paper,
            "frames/s",
            note=f"{note}; {sizes.speech_frames} windows, batch {batch}, {how}",
        ),
        BenchRow(
            AREA,
            "SpeechE training throughput, --chunk-frames 32",
            chunked,
            "frames/s",
            note=f"{note}; {sizes.chunk_frames} frames, {how}",
        ),
        BenchRow(
            AREA,
            "SpeechE training throughput, live model (21 frames, chunks)",
            live,
            "frames/s",
            note=f"{note}; {sizes.chunk_frames} frames, {how}",
        ),
    ]
    for label, speed, frames in (
        ("independent windows", paper, sizes.speech_frames),
        ("--chunk-frames 32", chunked, sizes.chunk_frames),
    ):
        epoch_s = PAPER_CORPUS_FRAMES / speed
        rows.append(
            BenchRow.judged(
                AREA,
                f"SpeechE epoch of a 206,000-frame corpus ({label})",
                epoch_s,
                "s",
                Goal(60, "s", strict=True),
                note=f"scaled per frame from {frames} frames (x {PAPER_CORPUS_FRAMES / frames:.0f})",
            )
        )
    rows.append(
        BenchRow(
            AREA,
            "DAE epoch of a 206,000-frame corpus",
            PAPER_CORPUS_FRAMES / dae,
            "s",
            note=f"scaled per frame from {sizes.dae_frames} frames (x {PAPER_CORPUS_FRAMES / sizes.dae_frames:.0f})",
        )
    )
    return rows + recurrence_rows(sizes.recurrence_windows, repeats, note)


def run(options: BenchOptions) -> list[BenchRow]:
    """On one torch thread (`train --threads 1`): on a shared 2-core machine two threads wait for
    each other (SpeechE's windows trained 5x slower at load 10), and one thread's CPU time is the
    clock the recurrence rows need."""
    saved = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return measure(QUICK_SIZES if options.quick else FULL_SIZES)
    finally:
        torch.set_num_threads(saved)

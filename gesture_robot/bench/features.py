"""Speech-feature speed: offline extraction of 20 s of audio per recipe, and the cost of one 10 ms
block in the live stream (median and p99), on a voice-like synthetic signal.

The offline goal is the model bench's ("20 s of audio offline <= 0.15 s warm" for the whole
pipeline, so the features of the published model's recipe must fit in it on their own). The live
stream has no goal beyond real time; its rows show that a 10 ms block costs a small part of
10 ms, and how large the occasional Praat segment analysis (prosody recipes) makes the p99.
"""

from __future__ import annotations

import functools
import logging
import time

import numpy as np
from tqdm import tqdm

from gesture_robot.audio import RECIPES, StreamingExtractor, extract_features
from gesture_robot.bench import BenchOptions, BenchRow, Goal

log = logging.getLogger(__name__)

AREA = "features"
MIC_SAMPLE_RATE = 48000  # a typical sound-card rate: the stream resamples it to the recipe's
BLOCK_SECONDS = 0.01
OFFLINE_GOAL_S = 0.15  # the project's goal: 20 s offline <= 0.15 s warm (whole pipeline)


@functools.lru_cache(maxsize=8)
def voice_like(seconds: float, sample_rate: int, seed: int = 0) -> np.ndarray:
    """Harmonic syllables with a gliding F0 and pauses, plus a little noise (float32, peak 0.8).

    Made once per (seconds, rate, seed) in a bench run and shared read-only: the areas ask for
    the same signals again (20 s at 16 kHz twice in `model`, each recipe's 1 s in `features`)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * sample_rate)) / sample_rate
    f0 = 150 + 50 * np.sin(2 * np.pi * 0.7 * t)
    phase = 2 * np.pi * np.cumsum(f0) / sample_rate
    voiced = sum(np.sin(k * phase) / k for k in range(1, 12))
    envelope = np.clip(np.sin(2 * np.pi * 2.5 * t), 0, None) ** 2 * (np.sin(2 * np.pi * 0.3 * t) > -0.6)
    signal = 0.3 * voiced * envelope + 0.003 * rng.standard_normal(t.size)
    samples = (signal / np.max(np.abs(signal)) * 0.8).astype(np.float32)
    samples.flags.writeable = False
    return samples


def offline_seconds(samples: np.ndarray, sample_rate: int, name: str, repeats: int) -> float:
    """Best of `repeats` warm runs (the first run warms caches and is not counted)."""
    recipe = RECIPES[name]
    extract_features(samples[:sample_rate], sample_rate, recipe)
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        extract_features(samples, sample_rate, recipe)
        best = min(best, time.perf_counter() - started)
    return best


def block_costs_ms(samples: np.ndarray, sample_rate: int, name: str) -> np.ndarray:
    """Wall time of every 10 ms `push` over the signal, in ms."""
    extractor = StreamingExtractor(RECIPES[name], sample_rate)
    block = int(BLOCK_SECONDS * sample_rate)
    costs = []
    for start in range(0, samples.size - block + 1, block):
        chunk = samples[start : start + block]
        began = time.perf_counter()
        extractor.push(chunk)
        costs.append(time.perf_counter() - began)
    return np.array(costs) * 1000.0


def run(options: BenchOptions) -> list[BenchRow]:
    from gesture_robot.blas import use_threads

    # One BLAS thread, as every command extracts features (generate's --threads 1, the model
    # process) and the model and steadied areas measure: with OpenBLAS's second thread, which
    # spins after each of the MFCC kernel's small products, beside Praat's own two pitch threads
    # on 2 cores, the published recipe's 20 s cost 8 % more CPU (load 11).
    use_threads(1)
    seconds, repeats = (1.0, 1) if options.quick else (20.0, 2)
    stream_seconds = 1.0 if options.quick else 6.0  # 600 blocks of 10 ms: a p99 over 6 blocks
    rows: list[BenchRow] = []
    for name in tqdm(RECIPES, desc="features", unit="recipe", disable=None):
        recipe = RECIPES[name]
        native = voice_like(seconds, recipe.sample_rate)
        offline = offline_seconds(native, recipe.sample_rate, name, repeats) * (20.0 / seconds)
        rows.append(
            BenchRow.judged(
                AREA,
                f"offline {name}, 20 s of audio",
                offline,
                "s",
                Goal(OFFLINE_GOAL_S, "s") if name == "iva19_trinity" else None,
                note=f"{recipe.sample_rate} Hz input, warm, best of {repeats}"
                + ("" if not options.quick else ", scaled from 1 s"),
            )
        )
        costs = block_costs_ms(voice_like(stream_seconds, MIC_SAMPLE_RATE), MIC_SAMPLE_RATE, name)
        realtime = float(costs.sum() / 1000.0 / stream_seconds)
        note = f"{MIC_SAMPLE_RATE} Hz blocks of 10 ms, {costs.size} blocks"
        rows.append(BenchRow(AREA, f"stream {name}: 10 ms block, median", float(np.median(costs)), "ms", note=note))
        rows.append(
            BenchRow(AREA, f"stream {name}: 10 ms block, p99", float(np.percentile(costs, 99)), "ms", note=note)
        )
        rows.append(
            BenchRow.judged(
                AREA,
                f"stream {name}: compute per audio second",
                realtime,
                "s/s",
                Goal(1.0, strict=True, label="real time"),
                note=f"max block {costs.max():.1f} ms",
            )
        )
    return rows

"""Model speed: streaming cost per window, 20 s offline, loading, start to first pose, generate.

Goals (issue 22): per window <= 1 ms median (the default model with its sampler); 20 s of audio
offline, features + model, the published recipe, warm, <= 0.2 s; `load_model` of a shipped model
in a fresh process <= 1 s; `gesture-robot generate` on 20 s of speech, the whole process, <= 1.5 s
with the default model and <= 2 s with `--model iva19_trinity --exact`; start to first pose in
a fresh process <= 2 s. The authors' own stack (TensorFlow) took 9.3 ms per window, ~1.0 s
offline and 5.9 s to start on this machine class when the goals were set; `bench --reference
DIR` measures it beside ours in the same run (bench/reference.py).

The model measured is the shipped published one (`iva19_trinity`) where it is installed, else the
shipped demo model, else the published architecture with random weights (speed depends on the
shapes, not on the weights); the note names which. Shipped models run in numpy (`load_model`),
on one BLAS thread as the daemon does (gesture_robot/blas.py).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from gesture_robot.bench import BenchOptions, BenchRow, Goal
from gesture_robot.model.steadied import EXACT_PHASES

if TYPE_CHECKING:
    from gesture_robot.model.gesture_model import GestureModel

log = logging.getLogger(__name__)

AREA = "model"
WINDOW_GOAL_MS = 1.0
OFFLINE_GOAL_S = 0.2
START_GOAL_S = 2.0
LOAD_GOAL_S = 1.0
GENERATE_DEFAULT_GOAL_S, GENERATE_PUBLISHED_GOAL_S = 1.5, 2.0
#: The speech `generate` is timed on: a 16 kHz file, as a microphone or most recordings give.
GENERATE_SAMPLE_RATE = 16000
DEFAULT_MODEL_NAME = "demo_model"
OFFLINE_SECONDS = 20.0
#: The shipped published model (gesture_robot/data/), the model these figures are about.
PUBLISHED_MODEL_NAME = "iva19_trinity"

#: A fresh interpreter: streaming path (no torch), features for the first window, first pose.
FIRST_POSE_SCRIPT = """
import sys
from gesture_robot.model.streaming import load_streamer
from gesture_robot.audio import extract_features
import numpy as np
streamer = load_streamer(sys.argv[1])
recipe = streamer.recipe
seconds = (streamer.future_frames + 2) / streamer.fps
samples = np.load(sys.argv[2])[: int(seconds * recipe.sample_rate)]
poses = streamer.push(extract_features(samples, recipe.sample_rate, recipe))
assert poses.shape[0] >= 1, poses.shape
"""


def _bench_model() -> tuple[Any, str, Path | None]:
    """(model, what it is, its checkpoint): the shipped published model where it is installed."""
    from gesture_robot.model import load_model
    from gesture_robot.paths import shipped_models

    shipped = shipped_models()
    if PUBLISHED_MODEL_NAME in shipped:
        return load_model(PUBLISHED_MODEL_NAME), "published IVA'19 model", shipped[PUBLISHED_MODEL_NAME]
    if DEFAULT_MODEL_NAME in shipped:
        return load_model(DEFAULT_MODEL_NAME), "shipped demo model", shipped[DEFAULT_MODEL_NAME]
    return _random_published_architecture(), "published architecture, random weights", None


def _random_published_architecture() -> "GestureModel":
    from gesture_robot.audio import RECIPES
    from gesture_robot.model.autoencoder import MotionAutoencoder, MotionAutoencoderConfig, PoseNormalisation
    from gesture_robot.model.gesture_model import GestureModel
    from gesture_robot.model.iva19 import TRINITY46
    from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig

    recipe = RECIPES["iva19_trinity"]
    encoder = SpeechEncoder(SpeechEncoderConfig(n_features=recipe.n_features, gru_flavour="keras_reset_before"))
    autoencoder = MotionAutoencoder(MotionAutoencoderConfig(138, 112), PoseNormalisation(np.zeros(138), np.ones(138)))
    return GestureModel(
        encoder,
        recipe=recipe,
        skeleton=TRINITY46,
        past_frames=30,
        future_frames=30,
        pad_frame=np.zeros(recipe.n_features),
        motion_autoencoder=autoencoder,
    )


def _default_model() -> Any:
    """The shipped default model (what `run` uses without `--model`), where it is installed."""
    from gesture_robot.model import load_model
    from gesture_robot.paths import shipped_models

    return load_model(DEFAULT_MODEL_NAME) if DEFAULT_MODEL_NAME in shipped_models() else None


def _streaming_rows(model: Any, what: str, features: np.ndarray) -> list[BenchRow]:
    """Median and p99 streaming cost per window of `model`, each row naming the model."""
    costs = _window_costs_ms(model, features)
    median, p99 = float(np.median(costs)), float(np.percentile(costs, 99))
    return [
        BenchRow.judged(
            AREA,
            f"streaming, per window (median), {what}",
            median,
            "ms",
            Goal(WINDOW_GOAL_MS, "ms"),
            note=f"{len(costs)} windows; numpy, 1 BLAS thread; authors' TF 9.3 ms",
        ),
        BenchRow(AREA, f"streaming, per window (p99), {what}", p99, "ms", note="same run"),
    ]


def _window_costs_ms(model: Any, features: np.ndarray) -> np.ndarray:
    """Wall time of each `push` of one frame that completes one window (warm), in ms."""
    streamer = model.streamer()
    streamer.push(features[: streamer.future_frames])  # fill the lookahead first
    costs = []
    for frame in features[streamer.future_frames :]:
        began = time.perf_counter()
        poses = streamer.push(frame[None])
        costs.append(time.perf_counter() - began)
        assert poses.shape[0] == 1
    return np.array(costs) * 1000.0


def _offline_seconds(
    model: Any, samples: np.ndarray, sample_rate: int, features: np.ndarray, repeats: int
) -> tuple[float, float]:
    """(features + model, model alone) for the whole signal (`features` its features), best of
    `repeats` warm runs."""
    # The single analysis (`--exact`): the authors' pipeline, whose timing the goal compares with;
    # steadied inference costs per phase (`bench --only steadied`).
    model.generate(samples[:sample_rate], sample_rate, EXACT_PHASES)  # warm-up
    best_total = best_model = float("inf")
    for _ in range(repeats):
        began = time.perf_counter()
        model.generate(samples, sample_rate, EXACT_PHASES)
        best_total = min(best_total, time.perf_counter() - began)
        began = time.perf_counter()
        model.predict_features(features)
        best_model = min(best_model, time.perf_counter() - began)
    return best_total, best_model


def _fresh_process_seconds(script: str, model_path: Path, samples_path: Path, repeats: int) -> float:
    """Median wall time of a new interpreter running `script` to its first pose."""
    return _median_wall_s([sys.executable, "-c", script, str(model_path), str(samples_path)], repeats)


def _median_wall_s(command: list[str], repeats: int) -> float:
    """Median wall time of `command` in a fresh process (one BLAS / OpenMP thread, as the daemon)."""
    times = []
    for _ in range(max(1, repeats)):
        began = time.perf_counter()
        subprocess.run(
            command,
            check=True,
            capture_output=True,
            timeout=300,
            env={**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
        )
        times.append(time.perf_counter() - began)
    return float(np.median(times))


def _command_rows(samples: np.ndarray, sample_rate: int, repeats: int) -> list[BenchRow]:
    """load_model in a fresh process, and `gesture-robot generate` on 20 s of speech, whole process."""
    import soundfile

    from gesture_robot.paths import shipped_models

    rows = []
    names = [name for name in (DEFAULT_MODEL_NAME, PUBLISHED_MODEL_NAME) if name in shipped_models()]
    with tempfile.TemporaryDirectory() as folder:
        wav = Path(folder) / "speech.wav"
        soundfile.write(wav, samples, sample_rate)
        for name in names:
            script = f"from gesture_robot.model import load_model; load_model({name!r})"
            load_s = _median_wall_s([sys.executable, "-c", script], repeats)
            rows.append(
                BenchRow.judged(
                    AREA,
                    f"load_model({name!r}), fresh process",
                    load_s,
                    "s",
                    Goal(LOAD_GOAL_S, "s"),
                    note=f"python start + import + load; median of {max(1, repeats)}",
                )
            )
        for name, extra, goal_s in (
            (DEFAULT_MODEL_NAME, [], GENERATE_DEFAULT_GOAL_S),
            (PUBLISHED_MODEL_NAME, ["--model", PUBLISHED_MODEL_NAME, "--exact"], GENERATE_PUBLISHED_GOAL_S),
        ):
            if name not in names:
                continue
            command = [
                sys.executable,
                "-m",
                "gesture_robot",
                "-q",
                "generate",
                str(wav),
                "-o",
                str(Path(folder) / "out.npz"),
                *extra,
            ]
            wall_s = _median_wall_s(command, repeats)
            rows.append(
                BenchRow.judged(
                    AREA,
                    f"generate 20 s of speech, whole process ({' '.join(extra) or 'default model'})",
                    wall_s,
                    "s",
                    Goal(goal_s, "s"),
                    note=f"{sample_rate} Hz WAV; median of {max(1, repeats)}",
                )
            )
    return rows


def run(options: BenchOptions) -> list[BenchRow]:
    from gesture_robot.audio import extract_features
    from gesture_robot.bench.features import voice_like
    from gesture_robot.blas import use_threads

    use_threads(1)
    model, what, model_path = _bench_model()
    sample_rate = model.recipe.sample_rate
    samples = voice_like(OFFLINE_SECONDS, sample_rate)
    features = extract_features(samples, sample_rate, model.recipe)
    n_windows = 100 if options.quick else features.shape[0] - model.future_frames
    repeats, starts = (1, 1) if options.quick else (3, 3)
    rows: list[BenchRow] = []
    with tqdm(total=4, desc="model", unit="figure", disable=None) as progress:
        rows += _streaming_rows(model, what, features[: model.future_frames + n_windows])
        default = _default_model()
        if default is not None:
            default_features = extract_features(
                voice_like(OFFLINE_SECONDS, default.recipe.sample_rate), default.recipe.sample_rate, default.recipe
            )
            rows += _streaming_rows(
                default, "default model with its sampler", default_features[: default.future_frames + n_windows]
            )
        progress.update(1)
        total, model_only = _offline_seconds(model, samples, sample_rate, features, repeats)
        rows.append(
            BenchRow.judged(
                AREA,
                "offline 20 s of audio, features + model (warm)",
                total,
                "s",
                Goal(OFFLINE_GOAL_S, "s"),
                note=f"{what}; one analysis (--exact); best of {repeats}; authors' stack ~1.0 s",
            )
        )
        rows.append(
            BenchRow(
                AREA,
                "offline 20 s of audio, model alone (warm)",
                model_only,
                "s",
                note=f"{features.shape[0]} windows, frame-wise layers shared between windows",
            )
        )
        progress.update(1)
        with tempfile.TemporaryDirectory() as folder:
            if model_path is None:
                model_path = model.save(Path(folder) / "bench_model.pt")
            samples_path = Path(folder) / "speech.npy"
            np.save(samples_path, samples[: 3 * sample_rate])
            start = _fresh_process_seconds(FIRST_POSE_SCRIPT, model_path, samples_path, starts)
        rows.append(
            BenchRow.judged(
                AREA,
                "start to first pose, fresh process (load_streamer)",
                start,
                "s",
                Goal(START_GOAL_S, "s"),
                note=f"python start + import + load + features of {model.future_frames + 2} frames + "
                f"first pose; median of {starts}; authors' stack 5.9 s",
            )
        )
        progress.update(1)
        rows += _command_rows(voice_like(OFFLINE_SECONDS, GENERATE_SAMPLE_RATE), GENERATE_SAMPLE_RATE, repeats)
        progress.update(1)
    return rows

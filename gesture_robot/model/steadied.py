"""Steadied inference: a model's output averaged over K sub-frame shifts of its feature analysis.

Why: the published IVA'19 recipe (`iva19_trinity`) computes each 20 fps frame from the first 512
samples (11.6 ms) of its 50 ms of audio (python_speech_features truncates the 2,940-sample window
to the FFT size, and every third 60 fps frame is kept). Which 11.6 ms that is depends on where
the audio happens to start, so delaying the audio by a couple of milliseconds changes the motion.
Running the analysis K times, shifted by fractions of a frame that cover the whole frame, and
averaging the K outputs removes that dependence (and the jitter it causes).

Shifts are centred on zero so that the ensemble adds no net delay: phase k reads the audio
`((k + 0.5) / K - 0.5) / fps` seconds later (K = 1: no shift, the plain analysis). A shifted
signal keeps the original length (zeros fill in at the edge it moves away from), so every phase
yields the same number of frames as the plain analysis, offline and streaming alike.

This is a layer above the feature extractor and the pose streamer: each phase is an ordinary
`StreamingExtractor` + `PoseStreamer` (offline: `extract_features` + `predict_features`) fed a
shifted copy of the audio, and only their poses meet here. Praat prosody, which averages all of
its frame anyway and is the costly part, runs once and is shared (`split_recipe`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from gesture_robot.audio import FeatureRecipe, StreamingExtractor
    from gesture_robot.audio.framing import ShiftedFrameStreams
    from gesture_robot.model.protocol import PoseModel
    from gesture_robot.model.streaming import PhasePoseStreamer


#: `--exact`: one analysis, no shift: the authors' own pipeline, frame for frame.
EXACT_PHASES = 1


def phases_for(exact: bool) -> int | None:
    """The phase count a command asks for: 1 with `--exact`, else None (the recipe's own)."""
    return EXACT_PHASES if exact else None


def analysis_shifts_samples(phases: int, fps: float, sample_rate: int) -> list[int]:
    """The K shifts in samples at `sample_rate`: round(((k + 0.5) / K - 0.5) * sample_rate / fps)."""
    frame_samples = sample_rate / fps
    return [int(round(((k + 0.5) / phases - 0.5) * frame_samples)) for k in range(phases)]


def shifted(samples: np.ndarray, shift_samples: int) -> np.ndarray:
    """y[n] = x[n + shift] for n in 0..N-1, zero outside x: the analysis reads `shift` samples later."""
    if shift_samples == 0:
        return samples
    out = np.zeros_like(samples)
    if shift_samples > 0:
        out[: max(0, samples.size - shift_samples)] = samples[shift_samples:]
    else:
        out[-shift_samples:] = samples[: samples.size + shift_samples]
    return out


def mean_over_phases(per_phase: Iterable[np.ndarray]) -> np.ndarray:
    """Average of the phases' poses (float64 sum, float32 result; one phase passes unchanged).

    Summed one phase at a time, in order (what np.mean over a stack of them does, bit for bit),
    so an iterator that makes each phase's poses only when asked holds one phase at a time.
    """
    total, count, first = None, 0, None
    for poses in per_phase:
        count += 1
        if first is None:
            first = poses
        elif total is None:
            total = first.astype(np.float64) + poses
        else:
            total += poses
    if first is None:
        raise ValueError("mean_over_phases needs at least one phase's poses")
    if total is None:
        return first
    return (total / count).astype(np.float32)


class StreamingShift:
    """`shifted` for a stream: push blocks, get the shifted signal's samples; `flush()` ends it.

    A positive shift drops the first `shift` samples and gives `shift` zeros at the end; a negative
    one starts with `-shift` zeros and holds back the newest `-shift` samples (dropped at the end).
    """

    def __init__(self, shift_samples: int):
        self.shift_samples = int(shift_samples)
        self.reset()

    def reset(self) -> None:
        self._to_skip = max(0, self.shift_samples)
        self._held = np.zeros(max(0, -self.shift_samples), dtype=np.float64)

    def push(self, block: np.ndarray) -> np.ndarray:
        block = np.asarray(block, dtype=np.float64)
        if self._to_skip:
            skipped = min(self._to_skip, block.size)
            self._to_skip -= skipped
            return block[skipped:]
        if self._held.size == 0:
            return block
        joined = np.concatenate([self._held, block])
        self._held = joined[block.size :].copy()  # a view would keep the whole block alive
        return joined[: block.size]

    def flush(self) -> np.ndarray:
        """The shifted signal's last samples (zeros for a positive shift); then starts over."""
        tail = np.zeros(max(0, self.shift_samples) - self._to_skip)
        self.reset()
        return tail


def split_recipe(recipe: "FeatureRecipe") -> tuple["FeatureRecipe", "FeatureRecipe | None"]:
    """(the components each phase shifts, the components all phases share) as two recipes.

    Praat prosody is shared: its frames average every 5.6 ms step of their 50 ms, so where the
    audio starts within a frame hardly moves them, and it is three quarters of the published
    recipe's streaming cost (bench). The spectral components (MFCC, spectrogram) are shifted.
    """
    shared = {name: getattr(recipe, name).shared_across_phases for name in recipe.components}
    shifted_components = tuple(name for name in recipe.components if not shared[name])
    shared_components = tuple(name for name in recipe.components if shared[name])
    if not shifted_components or not shared_components:
        return recipe, None
    return (
        dataclasses.replace(recipe, components=shifted_components),
        dataclasses.replace(recipe, components=shared_components),
    )


def join_columns(recipe: "FeatureRecipe", shifted_rows: np.ndarray, shared_rows: np.ndarray | None) -> np.ndarray:
    """The recipe's (n, F) frames from a phase's rows and the shared rows, in the recipe's column order."""
    if shared_rows is None:
        return shifted_rows
    shifted_recipe, shared_recipe = split_recipe(recipe)
    assert shared_recipe is not None, "shared rows come only from a recipe with shared components"
    out = np.empty((shifted_rows.shape[0], recipe.n_features), dtype=np.float32)
    slices = recipe.column_slices()
    for part_recipe, rows in ((shifted_recipe, shifted_rows), (shared_recipe, shared_rows)):
        for name, part_slice in part_recipe.column_slices().items():
            out[:, slices[name]] = rows[:, part_slice]
    return out


def steadied_positions(
    model: "PoseModel", samples: np.ndarray, sample_rate: int, phases: int | None = None
) -> np.ndarray:
    """Offline: positions (T, J, 3) averaged over `phases` shifted analyses (default: the recipe's).

    `phases=1` is the plain single analysis, `model.predict_features(extract_features(...))`.
    """
    from gesture_robot.audio.extract import OFFLINE_BLOCK_SECONDS, as_mono_samples

    mono = as_mono_samples(samples)
    block = max(1, int(OFFLINE_BLOCK_SECONDS * sample_rate))
    return steadied_positions_of_blocks(
        model, (mono[i : i + block] for i in range(0, mono.size, block)), sample_rate, phases
    )


def steadied_positions_of_blocks(
    model: "PoseModel", blocks: Iterable[np.ndarray], sample_rate: int, phases: int | None = None
) -> np.ndarray:
    """`steadied_positions` of the signal the blocks make up (any sizes: a file read block-wise).

    Memory holds a block and each phase's features (frames x features), never the whole signal.
    """
    features = PhaseFeatures(model.recipe, model.fps, sample_rate, phases)
    for block in blocks:
        features.push(block)
    return mean_over_phases(model.predict_features(f) for f in features.finish())


class PhaseFeatures:
    """Offline, a block at a time: the features each analysis phase reads (`steadied_positions`).

    `push(block)` feeds every phase's `StreamingShift` and `OfflineExtractor` (and the shared
    components' extractor, once); `finish()` -> one (T, F) float32 array per phase, equal bit for
    bit to `extract_features` of the whole shifted signal. One phase (K = 1) is the plain
    analysis with the whole recipe, as `extract_features` computes it.
    """

    def __init__(self, recipe: "FeatureRecipe", fps: float, sample_rate: int, phases: int | None = None):
        from gesture_robot.audio.extract import OfflineExtractor

        self.recipe = recipe
        self.phases = recipe.analysis_phases if phases is None else int(phases)
        if self.phases == EXACT_PHASES:
            shifted_recipe, shared_recipe = recipe, None
            shifts = [0]
        else:
            shifted_recipe, shared_recipe = split_recipe(recipe)
            shifts = analysis_shifts_samples(self.phases, fps, int(sample_rate))
        self._shifts = [StreamingShift(shift) for shift in shifts]
        self._extractors = [OfflineExtractor(shifted_recipe, sample_rate) for _ in shifts]
        self._shared = None if shared_recipe is None else OfflineExtractor(shared_recipe, sample_rate)
        self._rows: list[list[np.ndarray]] = [[] for _ in shifts]
        self._shared_rows: list[np.ndarray] = []

    @property
    def samples_pushed(self) -> int:
        return self._extractors[0].samples_pushed if self._shared is None else self._shared.samples_pushed

    def push(self, block: np.ndarray) -> None:
        if self._shared is not None:
            self._shared_rows.append(self._shared.push(block))
        for rows, shift, extractor in zip(self._rows, self._shifts, self._extractors):
            rows.append(extractor.push(shift.push(block)))

    def finish(self) -> list[np.ndarray]:
        shared = None
        if self._shared is not None:
            self._shared_rows.append(self._shared.flush())
            shared = np.concatenate(self._shared_rows)
        per_phase = []
        for rows, shift, extractor in zip(self._rows, self._shifts, self._extractors):
            rows.append(extractor.push(shift.flush()))
            rows.append(extractor.flush())
            own = np.concatenate(rows)
            rows.clear()
            frames = (
                own.shape[0] if shared is None else min(own.shape[0], shared.shape[0])
            )  # `shorten`, as one pipeline
            per_phase.append(join_columns(self.recipe, own[:frames], None if shared is None else shared[:frames]))
        return per_phase


class PhaseFeatureStream:
    """Streaming, the features each phase reads: `push(block) -> [phase k's new rows (n_k, F) float32]`.

    `recipe`: the components the phases shift (`split_recipe`); `flush()` ends the signal and
    starts a new one. Where they are one framed component computed at the input's own rate (the
    published recipe's MFCC: 44.1 kHz in, 44.1 kHz analysed), every phase comes from one
    `ShiftedFrameStreams` over the audio as it is (one pre-emphasis, gather and kernel call per
    block for all phases); else each phase is its own `StreamingShift` + `StreamingExtractor`.
    Either way phase k's rows are those of a `StreamingExtractor` fed the audio shifted by
    `shifts[k]` (to the rounding of one matrix product over all phases' frames, see there).
    """

    def __init__(self, recipe: "FeatureRecipe", input_sample_rate: int, shifts: list[int]):
        from gesture_robot.audio import StreamingExtractor

        self.recipe = recipe
        self.input_sample_rate = int(input_sample_rate)
        self.shifts = list(shifts)
        self._plain = StreamingExtractor(recipe, self.input_sample_rate)  # what one phase computes
        self.n_features = self._plain.n_features
        self._together: ShiftedFrameStreams | None = None
        self._shifts: list[StreamingShift] = []
        self._extractors: list[StreamingExtractor] = []
        self.reset()

    @property
    def latency_bound_seconds(self) -> float:
        """A phase's `StreamingExtractor.latency_bound_seconds` (the shifts' own lead aside)."""
        return self._plain.latency_bound_seconds

    def reset(self) -> None:
        from gesture_robot.audio import StreamingExtractor
        from gesture_robot.audio.extract import FeaturePipeline
        from gesture_robot.audio.framing import FrameStream, ShiftedFrameStreams

        streams = FeaturePipeline(self._plain.computed_recipe).streams
        same_rate = self.recipe.sample_rate == self.input_sample_rate and self._plain.exact
        if same_rate and len(streams) == 1 and isinstance(streams[0], FrameStream):
            self._together = ShiftedFrameStreams(streams[0], self.shifts)
            return
        self._together = None
        self._shifts = [StreamingShift(shift) for shift in self.shifts]
        self._extractors = [StreamingExtractor(self.recipe, self.input_sample_rate) for _ in self.shifts]

    def push(self, block: np.ndarray) -> list[np.ndarray]:
        if self._together is not None:
            from gesture_robot.audio.extract import as_mono_samples

            return [rows.astype(np.float32) for rows in self._together.push(as_mono_samples(block, "audio block"))]
        return [extractor.push(shift.push(block)) for shift, extractor in zip(self._shifts, self._extractors)]

    def flush(self) -> list[np.ndarray]:
        """End of the signal: each phase's last rows; then a new signal starts."""
        if self._together is not None:
            rows = [rows.astype(np.float32) for rows in self._together.flush()]
        else:
            rows = [
                np.concatenate([extractor.push(shift.flush()), extractor.flush()])
                for shift, extractor in zip(self._shifts, self._extractors)
            ]
        self.reset()
        return rows


def _phase_batch(streamer: object, phases: int) -> "PhasePoseStreamer | None":
    """The phases stepped together where the model's streamer can (a `PoseStreamer` without a sampler)."""
    from gesture_robot.model.streaming import PoseStreamer

    if phases < 2 or not isinstance(streamer, PoseStreamer) or streamer.draws:
        return None
    return streamer.phases(phases)


class SteadiedPoseStream:
    """Streaming: audio blocks in, averaged poses out; per phase a shifted extractor + a pose streamer.

    The shared components (prosody) run once, unshifted, and every phase joins their rows to its
    own. `push(block) -> (new_feature_frames, poses (m, J, 3))`: a pose leaves once every phase has
    produced it; `new_feature_frames` counts frames every phase has reached (what a caller aligns
    speech activity with). `finish()` ends the signal and returns the remaining poses. For any
    block sizes each phase's features equal the offline ones (for recipes that stream exactly),
    and the averaged poses equal the offline average to float32 rounding.
    """

    def __init__(self, model: "PoseModel", input_sample_rate: int, phases: int | None = None):
        from gesture_robot.audio import StreamingExtractor

        self.recipe = model.recipe
        self.phases = model.recipe.analysis_phases if phases is None else int(phases)
        self.input_sample_rate = int(input_sample_rate)
        self.shifts_samples = analysis_shifts_samples(self.phases, model.fps, self.input_sample_rate)
        shifted_recipe, shared_recipe = split_recipe(model.recipe)
        self.phase_features = PhaseFeatureStream(shifted_recipe, self.input_sample_rate, self.shifts_samples)
        self.shared_extractor = (
            None if shared_recipe is None else StreamingExtractor(shared_recipe, self.input_sample_rate)
        )
        first = model.streamer()
        self._batch = _phase_batch(first, self.phases)
        # The batch steps every phase; else one streamer each (the others built only then).
        self._streamers = (
            [] if self._batch is not None else [first] + [model.streamer() for _ in self.shifts_samples[1:]]
        )
        self._n_joints = model.n_joints
        self.reset()

    def reset(self) -> None:
        """A new, independent signal."""
        if self._batch is not None:
            self._batch.reset()
        for streamer in self._streamers:
            streamer.reset()
        self.phase_features.reset()
        empty_rows = np.zeros((0, self.phase_features.n_features), np.float32)
        self._rows = [empty_rows for _ in self.shifts_samples]
        self._shared = (
            None if self.shared_extractor is None else np.zeros((0, self.shared_extractor.n_features), np.float32)
        )
        self._pending = [np.zeros((0, self._n_joints, 3), np.float32) for _ in self.shifts_samples]
        self._frames = [0] * self.phases
        self._frames_reported = 0
        self._shared_dropped = 0  # shared rows every phase has used and that were let go

    @property
    def extra_latency_seconds(self) -> float:
        """Audio the latest-reading phase needs beyond the plain analysis (about half a frame)."""
        return max(0, max(self.shifts_samples)) / self.input_sample_rate

    def push(self, block: np.ndarray) -> tuple[int, np.ndarray]:
        if self.shared_extractor is not None:
            self._shared = np.concatenate([self._shared, self.shared_extractor.push(block)])
        for k, rows in enumerate(self.phase_features.push(block)):
            self._rows[k] = np.concatenate([self._rows[k], rows])
        self._feed_streamers()
        return self._take_frames(), self._take_poses()

    def finish(self) -> np.ndarray:
        """End of the signal: every phase's last poses, averaged; then ready for a new signal."""
        if self.shared_extractor is not None:
            self._shared = np.concatenate([self._shared, self.shared_extractor.flush()])
        for k, rows in enumerate(self.phase_features.flush()):
            self._rows[k] = np.concatenate([self._rows[k], rows])
        self._feed_streamers()  # what is left beyond the shortest part is cut
        if self._batch is not None:
            self._queue_batch(self._batch.finish())
        for k, streamer in enumerate(self._streamers):
            self._queue(k, streamer.finish())
        poses = self._take_poses()
        self.reset()
        return poses

    def _feed_streamers(self) -> None:
        """Each phase takes the frames both its own rows and the shared rows have reached."""
        if self._batch is not None:
            self._feed_batch()
            return
        for k, streamer in enumerate(self._streamers):
            done = self._frames[k]
            shared_left = None if self._shared is None else self._shared[done - self._shared_dropped :]
            ready = self._rows[k].shape[0] if shared_left is None else min(self._rows[k].shape[0], shared_left.shape[0])
            if not ready:
                continue
            features = join_columns(
                self.recipe, self._rows[k][:ready], None if shared_left is None else shared_left[:ready]
            )
            self._rows[k] = self._rows[k][ready:]
            self._frames[k] += ready
            self._queue(k, streamer.push(features))
        self._trim_shared()

    def _feed_batch(self) -> None:
        """All phases together take the frames every phase's rows and the shared rows have reached."""
        done = self._frames[0]  # the same for every phase: they advance together
        shared_left = None if self._shared is None else self._shared[done - self._shared_dropped :]
        ready = min(rows.shape[0] for rows in self._rows)
        if shared_left is not None:
            ready = min(ready, shared_left.shape[0])
        if not ready:
            return
        features = np.stack(
            [
                join_columns(self.recipe, rows[:ready], None if shared_left is None else shared_left[:ready])
                for rows in self._rows
            ]
        )
        self._rows = [rows[ready:] for rows in self._rows]
        self._frames = [done + ready] * self.phases
        assert self._batch is not None
        self._queue_batch(self._batch.push(features))
        self._trim_shared()

    def _queue_batch(self, poses: np.ndarray) -> None:
        """(m, K, J, 3) poses of every phase."""
        for k in range(self.phases):
            self._queue(k, poses[:, k])

    def _trim_shared(self) -> None:
        """Drop shared rows every phase has used."""
        if self._shared is None:
            return
        used = min(self._frames) - self._shared_dropped
        if used > 0:
            self._shared = self._shared[used:]
            self._shared_dropped += used

    def _queue(self, phase: int, poses: np.ndarray) -> None:
        if poses.shape[0]:
            self._pending[phase] = np.concatenate([self._pending[phase], poses.astype(np.float32, copy=False)])

    def _take_frames(self) -> int:
        ready = min(self._frames) - self._frames_reported
        self._frames_reported += ready
        return ready

    def _take_poses(self) -> np.ndarray:
        """The poses every phase has produced, averaged (`mean_over_phases`, phase by phase in order)."""
        ready = min(p.shape[0] for p in self._pending)
        out = mean_over_phases([p[:ready] for p in self._pending])
        self._pending = [p[ready:] for p in self._pending]
        return out

"""Speech sources for the daemon: a live microphone, a file (real time or as fast as possible),
and the speech player of speak mode.

Every source hands the features stage `AudioChunk`s (mono float32, the source's `sample_rate`,
stamped with the host monotonic time of the newest sample) through a `SampleRingBuffer`, so the
features stage neither knows nor cares where speech comes from. The microphone's blocks are
stamped from PortAudio's stream clock (the ADC time of the block), converted to the monotonic base.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol

import numpy as np

from gesture_robot.audio.devices import (
    DeviceInfo,
    _sounddevice,
    format_device_list,
    negotiate_sample_rate,
    resolve_device,
)
from gesture_robot.audio.ring_buffer import AudioChunk, SampleRingBuffer
from gesture_robot.errors import AudioError

log = logging.getLogger(__name__)

RING_SECONDS = 10.0
#: A capture stream that has not delivered its first block yet counts as starting, not lost,
#: for this long.
STARTUP_GRACE_S = 5.0
#: Speak mode's output clock counts as known once estimates this far apart in real time agree
#: within `SETTLED_AGREEMENT_S` (see `SpeechPlayer`).
SETTLED_AFTER_S = 0.3
SETTLED_CALLBACKS = 10
SETTLED_AGREEMENT_S = 0.003


class StreamTime(Protocol):
    """The times PortAudio gives a callback (sounddevice passes its C struct), s on the stream clock."""

    currentTime: float
    inputBufferAdcTime: float
    outputBufferDacTime: float


class CallbackStatus(Protocol):
    """sounddevice's `CallbackFlags`: what went wrong since the last callback."""

    input_overflow: bool


class PortAudioStream(Protocol):
    """What the sources use of a sounddevice `InputStream` / `OutputStream`."""

    @property
    def active(self) -> bool: ...

    def start(self) -> None: ...

    def abort(self) -> None: ...

    def close(self) -> None: ...


class SpeechSource(ABC):
    """Start, read chunks of new samples, supervise, stop."""

    sample_rate: int

    @abstractmethod
    def start(self) -> None:
        """Begin producing audio. Raises `AudioError` with the fix when it cannot."""

    @abstractmethod
    def stop(self) -> None:
        """Stop producing audio; safe to call twice."""

    @abstractmethod
    def read(self, timeout_s: float, at_least: int = 1) -> AudioChunk:
        """Samples that arrived since the last read (waits up to `timeout_s` until at least
        `at_least` are in: `SampleRingBuffer.read_all`)."""

    @property
    def finished(self) -> bool:
        """True once a finite source has delivered everything."""
        return False

    @property
    def lost(self) -> bool:
        """True while a live device is gone (the robot rests; `supervise` tries to reopen)."""
        return False

    def supervise(self) -> None:
        """Called a few times a second by the features thread: detect loss, reopen."""


#: Blocks a file source decodes at once (0.5 s at 10 ms blocks): delivered one by one as before.
READ_BLOCKS = 50


class FileSource(SpeechSource):
    """A file played in real time: a thread writes `block_seconds` blocks on absolute deadlines,
    each stamped with the time it was "captured", exactly as a microphone would deliver them to
    the reader (blocks no reader is waiting for yet go in with the next: `_may_hold`).

    The file is read a block at a time as it plays (`AudioReader`, as `generate` reads), so a
    6-hour file takes the memory of a short one; its header is checked at construction. A file
    found damaged as it plays (non-finite samples, a decoder failure) is an `AudioError` from
    `read` once the audio before it has been delivered."""

    def __init__(
        self, path: str | Path, block_seconds: float = 0.01, trailing_silence_s: float = 0.0, skip_seconds: float = 0.0
    ):
        from gesture_robot.audio.loading import AudioReader

        self.path = Path(path)
        self._reader = AudioReader(self.path)
        self.sample_rate = self._reader.sample_rate
        self._skip_samples = int(skip_seconds * self.sample_rate)  # a restarted stage resumes mid-file
        # Trailing silence lets the model's lookahead flush and the robot blend to rest at the end.
        self._pad_samples = int(trailing_silence_s * self.sample_rate)
        self.block_samples = max(1, int(round(block_seconds * self.sample_rate)))
        self.ring = SampleRingBuffer(int(RING_SECONDS * self.sample_rate), self.sample_rate)
        self.samples_played = 0
        self.error: AudioError | None = None
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._play, name="file-source", daemon=True)
        self._thread.start()

    def _blocks(self) -> Iterator[np.ndarray]:
        """The file from `skip_seconds` on, then the trailing silence, in blocks of at most `block_samples`.

        Decoded `READ_BLOCKS` blocks at a time: each decoder call and its checks cost about as much
        as one 10 ms block's delivery (3 % of a core at 100 blocks a second, 2026-12-22).
        """
        skip = self._skip_samples
        for chunk in self._reader.blocks(self.block_samples * READ_BLOCKS):
            for start in range(0, chunk.size, self.block_samples):
                block = chunk[start : start + self.block_samples]
                cut = min(skip, block.size)
                skip -= cut
                if block.size > cut:
                    yield block[cut:]
        pad = self._pad_samples
        while pad > 0:
            yield np.zeros(min(pad, self.block_samples), dtype=np.float32)
            pad -= self.block_samples

    def _play(self) -> None:
        start = time.monotonic()
        held: list[np.ndarray] = []  # blocks due, held back while the waiting reader needs more (`_may_hold`)
        taken = 0  # samples taken from the file so far: the last one's due time is start + taken / rate
        # Whether the last write woke the reader: it is not waiting for the next block yet (and
        # asking would only take the ring's lock from under it as it wakes).
        woke: bool | None = False
        try:
            for block in self._blocks():
                taken += block.size
                due = start + taken / self.sample_rate
                if not woke and self._may_hold(sum(b.size for b in held) + block.size, due):
                    held.append(block)
                    continue
                woke = self._deliver(held + [block], due)
                if woke is None:
                    return
                held = []
        except AudioError as exc:
            self.error = exc
        finally:
            if held:  # the end of the file, or a damaged part: what came before it is delivered first
                self._deliver(held, start + taken / self.sample_rate)
            self._done.set()

    def _may_hold(self, samples: int, due_s: float) -> bool:
        """Whether `samples` that fall due at `due_s` may wait for the next block: a reader waits
        for more than that, and will still be waiting a block after the next one is due. Written
        together with the next, they wake it at the same moment with the same samples and stamp
        as when written one by one, and this thread wakes once instead of once a block (the live
        model stage waits for its next pose's samples: 60 wake-ups a second here instead of 100,
        each 15-60 us of CPU on this project's machine)."""
        reader = self.ring.waiting_reader()
        if reader is None:
            return False
        needed, wait_ends_s = reader
        return samples < needed and due_s + 2 * self.block_samples / self.sample_rate <= wait_ends_s

    def _deliver(self, blocks: list[np.ndarray], due_s: float) -> bool | None:
        """Write `blocks` (the newest due at `due_s`) at that moment: whether that woke the reader,
        None once stopped."""
        if self._stop.wait(max(0.0, due_s - time.monotonic())):
            return None
        samples = blocks[0] if len(blocks) == 1 else np.concatenate(blocks)
        # Stamped with when its last sample was "captured" (its real-time due instant), as a
        # microphone's ADC time is, not when this thread woke: a late wake-up is delay the
        # daemon's latency figure must count, not hide.
        woke = self.ring.write(samples, newest_sample_time_s=due_s)
        self.samples_played += samples.size
        return woke

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)

    def read(self, timeout_s: float, at_least: int = 1) -> AudioChunk:
        chunk = self.ring.read_all(timeout_s, at_least)
        if self.error is not None and chunk.samples.size == 0 and self.ring.available() == 0:
            raise self.error
        return chunk

    @property
    def finished(self) -> bool:
        return self._done.is_set() and self.ring.available() == 0 and self.error is None


class DelayLine:
    """Microphone -> speakers delayed by `delay_s` (for `--delay-audio`): writer and reader are
    two PortAudio callbacks; the reader starts `delay_s` behind and re-synchronises if the two
    device clocks drift apart by more than `resync_s`. The window is wide (0.2 s) because some
    host APIs run callbacks in bursts (ALSA through PulseAudio: measured), and a narrow one
    re-synchronised so often that whole words were skipped; the delay therefore holds within
    that window, not to the sample."""

    def __init__(self, delay_s: float, sample_rate: int, resync_s: float = 0.2):
        self.delay_samples = int(round(delay_s * sample_rate))
        self._buffer = np.zeros(self.delay_samples + 4 * sample_rate, dtype=np.float32)
        self._resync = int(resync_s * sample_rate)
        self._written = 0
        self._read = -self.delay_samples
        self.resyncs = 0

    def write(self, block: np.ndarray) -> None:
        n = block.size
        idx = (self._written + np.arange(n)) % self._buffer.size
        self._buffer[idx] = block
        self._written += n

    def output_callback(
        self, outdata: np.ndarray, frames: int, stream_time: StreamTime, status: CallbackStatus
    ) -> None:
        """PortAudio's output callback: the delayed microphone into the stream's one channel."""
        self.read_into(outdata[:, 0])

    def read_into(self, out: np.ndarray) -> None:
        n = out.size
        lag = self._written - self._read
        if abs(lag - self.delay_samples) > self._resync:
            self._read = self._written - self.delay_samples
            self.resyncs += 1
        positions = self._read + np.arange(n)
        valid = (positions >= 0) & (positions < self._written)
        out[:] = 0.0
        out[valid] = self._buffer[positions[valid] % self._buffer.size]
        self._read += n


class MicrophoneSource(SpeechSource):
    """Live capture through PortAudio, callback into a ring buffer.

    `device`: index, name substring, or None for the default input. The device is opened at
    `preferred_rate` when it takes it, otherwise at a rate it supports (the features stage
    resamples). A stream that stops delivering for `lost_after_s` counts as lost: it is closed
    and reopened every `retry_s` until the device is back.
    """

    def __init__(
        self,
        device: str | int | None,
        preferred_rate: int,
        block_seconds: float = 0.01,
        lost_after_s: float = 0.5,
        retry_s: float = 1.0,
        delay_output_s: float | None = None,
        output_device: str | int | None = None,
    ):
        self.device_spec = device
        self.device: DeviceInfo = resolve_device(device, "input")
        self.sample_rate = negotiate_sample_rate(self.device, preferred_rate, "input")
        self.block_samples = max(1, int(round(block_seconds * self.sample_rate)))
        self.ring = SampleRingBuffer(int(RING_SECONDS * self.sample_rate), self.sample_rate)
        self.lost_after_s = lost_after_s
        self.retry_s = retry_s
        self.overflows = 0
        self.reopens = 0
        self._stream: PortAudioStream | None = None
        self._last_callback_s = 0.0
        self._opened_s = 0.0
        self._first_callback_s = 0.0
        self._callbacks = 0
        self._delivering = False
        self._next_retry_s = 0.0
        self._lost = False
        self._stopped = False
        self._delay = DelayLine(delay_output_s, self.sample_rate) if delay_output_s else None
        self._output_device = output_device
        self._output_stream: PortAudioStream | None = None

    # -- PortAudio callbacks (real-time thread: no locks held long, no logging) --
    def _on_input(self, indata: np.ndarray, frames: int, stream_time: StreamTime, status: CallbackStatus) -> None:
        now = time.monotonic()
        if status.input_overflow:
            self.overflows += 1
        # ADC time of the block's first sample on the stream clock -> monotonic time of its last.
        newest = now - (stream_time.currentTime - stream_time.inputBufferAdcTime) + (frames - 1) / self.sample_rate
        if not np.isfinite(newest) or stream_time.inputBufferAdcTime == 0:
            newest = now
        mono = indata[:, 0]
        self.ring.write(mono, min(newest, now))
        if self._callbacks == 0:
            self._first_callback_s = now
        self._callbacks += 1
        if self._delay is not None:
            self._delay.write(mono.copy())
        self._last_callback_s = now

    def _open(self) -> None:
        sd = _sounddevice()
        self.device = resolve_device(self.device_spec, "input")
        try:
            stream = sd.InputStream(
                device=self.device.index,
                channels=1,
                samplerate=self.sample_rate,
                blocksize=self.block_samples,
                dtype="float32",
                latency="low",
                callback=self._on_input,
            )
            stream.start()
        except Exception as exc:  # PortAudioError / ValueError from sounddevice
            raise AudioError(
                f"cannot open microphone '{self.device.name}' ({exc}); devices:\n{format_device_list('input')}"
            ) from exc
        self._stream = stream
        self._opened_s = self._last_callback_s = time.monotonic()
        self._callbacks = 0
        self._delivering = False
        delay = self._delay
        if delay is not None and self._output_stream is None:
            out_device = resolve_device(self._output_device, "output")
            self._output_stream = output_stream = sd.OutputStream(
                device=out_device.index,
                channels=1,
                samplerate=self.sample_rate,
                dtype="float32",
                blocksize=self.block_samples,
                callback=delay.output_callback,
            )
            # Not compensated: the streams' own buffering comes on top of the delay line (75 ms
            # measured with ALSA -> PulseAudio, where PortAudio reported 145 ms, so its figure
            # cannot be subtracted safely); the gestures lag their audio by more than the
            # lookahead anyway (processing latency, see --stats).
            output_stream.start()
            log.info(
                "--delay-audio: microphone -> '%s' delayed by %.0f ms (plus the sound streams' buffering)",
                out_device.name,
                delay.delay_samples / self.sample_rate * 1e3,
            )
        log.info(
            "microphone '%s' open at %d Hz, %d-sample blocks", self.device.name, self.sample_rate, self.block_samples
        )

    def start(self) -> None:
        self._stopped = False
        self._open()

    def _close_stream(self) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            try:
                stream.abort()
                stream.close()
            except Exception as exc:  # the device may already be gone
                log.debug("closing the lost stream: %s", exc)

    def stop(self) -> None:
        self._stopped = True
        self._close_stream()
        if self._output_stream is not None:
            try:
                self._output_stream.abort()
                self._output_stream.close()
            except Exception as exc:
                log.debug("closing the delay output: %s", exc)
            self._output_stream = None

    def read(self, timeout_s: float, at_least: int = 1) -> AudioChunk:
        chunk = self.ring.read_all(timeout_s, at_least)
        if chunk.dropped_samples:
            log.warning(
                "audio: %d samples overwritten before they were read (features stage too slow)", chunk.dropped_samples
            )
        return chunk

    @property
    def lost(self) -> bool:
        return self._lost

    def supervise(self) -> None:
        if self._stopped:
            return
        now = time.monotonic()
        if not self._lost:
            silent_for = now - self._last_callback_s
            inactive = self._stream is None or not self._stream.active
            if not self._delivering:
                # A new capture stream may take a while to deliver its first block (ALSA through
                # PulseAudio: ~1.9 s measured here, the audio of that time never arrives); that
                # is a slow start, not a lost device.
                if self._callbacks > 0:
                    self._delivering = True
                    log.info(
                        "microphone '%s' delivering audio (first block %.1f s after opening)",
                        self.device.name,
                        self._first_callback_s - self._opened_s,
                    )
                elif not inactive and now - self._opened_s < STARTUP_GRACE_S:
                    return
            if inactive or silent_for > self.lost_after_s:
                self._lost = True
                log.warning(
                    "microphone '%s' lost (no audio for %.1f s): resting, retrying every %.0f s",
                    self.device.name,
                    silent_for,
                    self.retry_s,
                )
                self._close_stream()
                self._next_retry_s = now + self.retry_s
            return
        if now >= self._next_retry_s:
            try:
                self._open()
            except AudioError as exc:
                # Back off (1 s, 2 s, 4 s, at most 5 s): each failed open makes PortAudio print.
                self._retry_wait_s = min(5.0, 2 * getattr(self, "_retry_wait_s", self.retry_s / 2))
                self._next_retry_s = now + self._retry_wait_s
                log.info(
                    "microphone still unavailable, next try in %.0f s: %s", self._retry_wait_s, str(exc).splitlines()[0]
                )
                return
            self._retry_wait_s = self.retry_s / 2
            self._lost = False
            self.reopens += 1
            log.warning("microphone back: '%s'", self.device.name)


@functools.lru_cache(maxsize=16)
def output_device(device: str | int | None, sample_rate: int) -> tuple[DeviceInfo, int]:
    """The output device `device` names (None: the default) and the rate it plays `sample_rate`
    at, looked up once per process: PortAudio's device list is fixed once it is initialised, and
    the look-up (the device list read twice, the device opened on trial at each rate) took 8-46 ms
    of each say's way to its first sound here. A look-up that fails is not kept."""
    found = resolve_device(device, "output")
    return found, negotiate_sample_rate(found, sample_rate, "output")


class SpeechPlayer:
    """Speak mode: plays samples through an output stream and tells where playback is.

    Why the stream clock: gestures computed ahead for the whole utterance must move with the
    voice the listener hears, i.e. with the DAC, not with when we handed samples to PortAudio.
    Each callback says at which monotonic time its first sample reaches the DAC, which gives an
    estimate of when sample 0 was (or will be) heard: `dac_time - index / rate`. While the
    output buffer first fills, callbacks come back to back and some host APIs (ALSA through
    PulseAudio, measured here) report too small a latency, so those estimates are early by up
    to the buffer's length (~0.2 s); once playback runs they settle. The heard clock therefore
    takes the latest of all estimates (`heard_start_s`), which also follows an underrun (the
    voice really is late then), and is only trusted once callbacks spread over
    `SETTLED_AFTER_S` of real time confirm it (measured: the first five callbacks of a stream on
    the PulseAudio null sink all claimed a start 1.73 s too early, agreeing with each other).
    """

    def __init__(self, samples: np.ndarray, sample_rate: int, device: str | int | None = None):
        self.device, self.sample_rate = output_device(device, sample_rate)
        if self.sample_rate != sample_rate:
            from gesture_robot.audio.resample import resample

            samples = resample(samples, sample_rate, self.sample_rate).astype(np.float32)
        self.samples = np.ascontiguousarray(samples, dtype=np.float32)
        self._next_index = 0
        self._heard_start_s: float | None = None  # monotonic time at which sample 0 is heard
        self._candidate_s: float | None = None  # the estimate callbacks are confirming
        self._agreeing_since_s = float("inf")  # since when they confirm it
        self._agreeing_callbacks = 0
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._first_callback = threading.Event()
        self._stream: PortAudioStream | None = None

    @property
    def duration_s(self) -> float:
        return self.samples.size / self.sample_rate

    def _on_output(self, outdata: np.ndarray, frames: int, stream_time: StreamTime, status: CallbackStatus) -> None:
        now = time.monotonic()
        start = self._next_index
        chunk = self.samples[start : start + frames]
        outdata[: chunk.size, 0] = chunk
        outdata[chunk.size :, 0] = 0.0
        dac = now + (stream_time.outputBufferDacTime - stream_time.currentTime)
        if not np.isfinite(dac) or stream_time.outputBufferDacTime == 0:
            dac = now
        estimate = dac - start / self.sample_rate
        with self._lock:
            if self._candidate_s is None or estimate > self._candidate_s + SETTLED_AGREEMENT_S:
                self._candidate_s = estimate  # a later estimate: wait for it to be confirmed
                self._agreeing_since_s = now
                self._agreeing_callbacks = 0
            self._agreeing_callbacks += 1
            self._heard_start_s = estimate if self._heard_start_s is None else max(self._heard_start_s, estimate)
        self._next_index = start + frames
        self._first_callback.set()
        if self._next_index >= self.samples.size + self.sample_rate // 10:
            self._done.set()

    def start(self) -> None:
        sd = _sounddevice()
        try:
            stream = sd.OutputStream(
                device=self.device.index,
                channels=1,
                samplerate=self.sample_rate,
                dtype="float32",
                callback=self._on_output,
            )
            self._stream = stream
            stream.start()
        except Exception as exc:
            raise AudioError(
                f"cannot open speaker '{self.device.name}' ({exc}); devices:\n{format_device_list('output')}"
            ) from exc
        log.info("speaking %.1f s through '%s' at %d Hz", self.duration_s, self.device.name, self.sample_rate)

    def wait_first_callback(self, timeout_s: float) -> bool:
        """Wait until the stream's first callback has filled its first buffer (False after `timeout_s`)."""
        return self._first_callback.wait(timeout_s)

    @property
    def heard_start_s(self) -> float | None:
        """Monotonic time at which the first sample is heard; None before the first callback."""
        with self._lock:
            return self._heard_start_s

    def position_s(self, now_s: float) -> float | None:
        """Seconds of the utterance heard at monotonic time `now_s` (negative before it starts);
        None until `SETTLED_CALLBACKS` callbacks spread over `SETTLED_AFTER_S` of real time agree
        (the back-to-back callbacks that first fill the buffer cannot tell)."""
        with self._lock:
            start, since, count = self._heard_start_s, self._agreeing_since_s, self._agreeing_callbacks
        if start is None or now_s - since < SETTLED_AFTER_S or count < SETTLED_CALLBACKS:
            return None
        return now_s - start

    @property
    def finished(self) -> bool:
        return self._done.is_set()

    def stop(self) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            try:
                stream.abort()
                stream.close()
            except Exception as exc:
                log.debug("closing the speaker stream: %s", exc)

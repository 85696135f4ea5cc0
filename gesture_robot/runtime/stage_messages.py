"""The messages of the features/model stage's pipes, one type each, so mypy checks both ends, and
the specs its processes start with (`ModelSpec`, `SourceSpec`).

Three pipes carry them: the daemon (`model_process.ModelProcess`) and its features/model child
(`model_child`), and that child and its speech preparer (`speech_prep`). `model_process`'s
docstring says what each message means and when it is sent; here is what it holds.

NamedTuples: `multiprocessing` pickles one as its class and a tuple, about as cheap as the bare
tuples these once were (the child sends `Poses` 20+ times a second). A receiver tells them apart
by type (`isinstance`, `match`), never by position or by equality: two messages without fields
(`Go()`, `Stop()`) are equal tuples.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any, NamedTuple, TypeAlias

import numpy as np

from gesture_robot.model.sampling import SamplingOptions


# --- what the child (`SourceSpec`, `ModelSpec`) and the preparer (`ModelSpec`) start with ---------
@dataclass(frozen=True)
class SourceSpec:
    """What the child opens: a file (real time) or a microphone; None: no live source (speak only)."""

    input_path: str | None = None
    device: str | None = None
    block_seconds: float = 0.01
    delay_output_s: float | None = None
    output_device: str | None = None
    trailing_silence_s: float = 2.0
    live: bool = True
    skip_seconds: float = 0.0  # a restarted stage resumes a file where real time has reached


@dataclass(frozen=True)
class ModelSpec:
    """How the child and the preparer load and run the model (both are sent it as they start)."""

    model_path: str | None
    vad_aggressiveness: int = 2
    silence_to_rest_seconds: float = 0.6
    torch_threads: int = 1
    log_level: int = logging.INFO
    #: Shifted feature analyses averaged (`model.steadied`): None the recipe's, 1 the single one.
    analysis_phases: int | None = None
    #: How a model with a sampler draws (config [model] seed / temperature); None: its own default.
    sampling: SamplingOptions | None = None
    #: Whether speak requests can come (speak mode, `[api] speak_dirs`): the speech preparer then
    #: starts with the stage, so the first request does not wait for its model to load.
    speak_requests: bool = False
    #: The live source's model (config `[model]` `live_model`); None: `model_path`'s.
    live_model_path: str | None = None


# --- child -> daemon ----------------------------------------------------------------------
class Ready(NamedTuple):
    """The child's model is loaded and its source open (or there is none: `sample_rate` 0)."""

    sample_rate: int
    source: str
    fps: float
    future_frames: int
    #: The recipe's longest burst of work, s: part of the watchdog's limit (`model_stall_limit_s`).
    work_period_s: float
    joint_names: tuple[str, ...]
    #: (J, 3) the model's training mean pose: the skeleton's neutral where its mapping has none.
    mean_pose: np.ndarray
    model: str
    #: The bandwidth an input needs for this model, and the one it learned from, Hz.
    needed_band_hz: float
    trained_band_hz: float
    #: The skeleton neutral its checkpoint stores (`retarget.neutral.stored_neutral`; None: none), as stored:
    #: the retargeter's neutral before the mapping's and `mean_pose`'s.
    dataset_neutral: dict[str, Any] | None = None


class Band(NamedTuple):
    """The live input's measured bandwidth, Hz (once)."""

    measured_hz: float


class Poses(NamedTuple):
    """m poses the live stage computed, each with its own audio capture time.

    The per-pose scalars are tuples of Python numbers, not arrays: 20 messages a second live, and
    an array costs its pickling and unpickling on either side of the pipe (half of the message's)."""

    positions: np.ndarray  # (m, J, 3) float32
    first_frame_index: int
    newest_audio_s: tuple[float, ...]  # (m,) monotonic s
    speaking: tuple[bool, ...]  # (m,)
    computed_s: float  # when the model stage finished them, monotonic s
    audio_level_db: tuple[float, ...]  # (m,) dB re full scale


class Beat(NamedTuple):
    """The child's heartbeat, and whether its live source is lost."""

    lost: bool


class Speech(NamedTuple):
    """A speak request's whole utterance, prepared."""

    request: int
    positions: np.ndarray  # (T, J, 3)
    speaking: np.ndarray  # (T,) bool
    samples: np.ndarray  # (n,) float32
    sample_rate: int


class SpeechFirst(NamedTuple):
    """Say's first part of a request (`speech_prep.first_part`); its `Speech` follows."""

    request: int
    positions: np.ndarray  # (n, J, 3)
    speaking: np.ndarray  # (n,) bool
    samples: np.ndarray  # the whole utterance's
    sample_rate: int


class SpeechError(NamedTuple):
    """Why a speak request could not be prepared (a message for the user)."""

    request: int
    message: str


class Finished(NamedTuple):
    """The input file has ended."""


class StageFailed(NamedTuple):
    """The child failed: the exception's type name and its message."""

    error_type: str
    message: str


#: What the daemon reads from its features/model child.
ChildMessage: TypeAlias = Ready | Band | Poses | Beat | Speech | SpeechFirst | SpeechError | Finished | StageFailed
#: What the preparer answers a request with, and so what the child passes on for it.
SpeechAnswer: TypeAlias = Speech | SpeechFirst | SpeechError


# --- daemon -> child ----------------------------------------------------------------------
class Go(NamedTuple):
    """The control loop is ready: start the source."""


class Speak(NamedTuple):
    """Prepare a speak file; with `first_part_s`, say's first part first."""

    request: int
    path: str
    timeout_s: float
    first_part_s: float | None


class Stop(NamedTuple):
    """End (the child, or the preparer)."""


#: What the features/model child reads from the daemon.
DaemonMessage: TypeAlias = Go | Speak | Stop


# --- child -> preparer (after the `ModelSpec` it starts with) ---------------------------------
class Prepare(NamedTuple):
    """Prepare a speak file whole."""

    request: int
    path: str


#: What the speech preparer reads once it has its `ModelSpec`.
PreparerMessage: TypeAlias = Prepare | Stop

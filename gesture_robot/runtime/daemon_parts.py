"""What a running daemon is made of, and what may be asked of those parts while it runs.

`Daemon` builds the parts, runs them and stops them; the control API (`runtime.daemon_control`)
and the browser console (`runtime.console_state`) read and steer them. Those two depend on this
module, not on `runtime.daemon`, so the daemon can import them without an import circle: the
parts sit below everything that uses them. A part is None until the daemon has built it.
"""

from __future__ import annotations

import logging
import queue
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from gesture_robot.config import DaemonConfig
from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.errors import ConfigError
from gesture_robot.paths import shown
from gesture_robot.runtime.api_records import ApiRecords
from gesture_robot.runtime.signals import ShutdownRequest
from gesture_robot.runtime.speech_prep import FIRST_PART_S

if TYPE_CHECKING:
    import numpy as np

    from gesture_robot.api.server import ControlApiServer
    from gesture_robot.control import GestureController
    from gesture_robot.retarget import Retargeter
    from gesture_robot.robot.bus import ServoBus
    from gesture_robot.runtime.control_loop import ControlLoop
    from gesture_robot.runtime.latency import RuntimeStats
    from gesture_robot.runtime.model_process import ModelProcess
    from gesture_robot.runtime.monitor import HealthMonitor
    from gesture_robot.runtime.pipeline import PoseFrame
    from gesture_robot.runtime.recorder import CommandRecorder
    from gesture_robot.runtime.say import DaemonWords, WordRetargeter
    from gesture_robot.runtime.speak import SpeakMode, SpeakRequest
    from gesture_robot.runtime.watchdog import Watchdog

log = logging.getLogger(__name__)

#: Poses the queue from the model stage holds (4 s at 20 fps); the playout buffer holds the rest.
POSE_QUEUE_FRAMES = 80

Part = TypeVar("Part")


def built(part: Part | None, name: str) -> Part:
    """`part`, which the daemon builds before anything that asks for it runs (the API serves, the
    control thread starts only after); a RuntimeError naming it otherwise."""
    if part is None:
        raise RuntimeError(f"the daemon's {name} is not built yet")
    return part


class DaemonParts:
    """The robot, the config and every stage object of one run, with the operations the API may
    ask of them (amplitude, speak, say)."""

    def __init__(self, config: DaemonConfig, say_voice: str | None = None):
        self.config = config
        self.say_voice = say_voice  # the TTS voice for --say and /say when the request names none
        self.control_period_s = config.control.control_period_s
        self.robot: RobotDescription = load_robot(config.robot.file)
        self.shutdown = ShutdownRequest()
        self.poses: queue.Queue[PoseFrame] = queue.Queue(maxsize=POSE_QUEUE_FRAMES)
        self.amplitude = config.control.amplitude
        self.live_cpu_fraction = float("nan")  # process CPU time / wall time while live (all processes)
        self.model_process: ModelProcess | None = None
        self.watchdog: Watchdog | None = None
        self.bus: ServoBus | None = None
        self.fps = 0.0  # the model's frame rate, once known
        self.joint_names: tuple[str, ...] = ()  # the model's skeleton, once known
        self.mean_pose: np.ndarray | None = None  # (J, 3) the model's training mean pose, once known
        self.dataset_neutral: Any = None  # the skeleton neutral the model's checkpoint stores, if any
        self.retargeter: Retargeter | WordRetargeter | None = None
        self.controller: GestureController | None = None
        self.control: ControlLoop | None = None
        self.stats: RuntimeStats | None = None
        self.recorder: CommandRecorder | None = None
        self.speaker: SpeakMode | None = None  # live runs only (speak mode and the API's /speak)
        self.words: DaemonWords | None = None  # live runs only: say, transcripts, live words
        self.api_server: ControlApiServer | None = None
        self.api_records: ApiRecords | None = None  # records started from the API (the console)
        self.monitor: HealthMonitor | None = None
        self.control_failed = False

    def set_amplitude(self, amplitude: float) -> None:
        """Gesture amplitude around rest, 0..1.5 (the controller keeps every limit at any value)."""
        self.amplitude = amplitude
        built(self.controller, "controller").set_amplitude(amplitude)
        log.info("amplitude %.2f", amplitude)

    def rest_reasons(self) -> list[str]:
        """Why the model process makes the robot rest now, besides silence (none without one)."""
        process = self.model_process
        if process is None:
            return []
        if process.error is not None:
            return ["model stage failed"]
        if process.lost:
            return ["microphone lost"]
        return []

    @property
    def speak(self) -> SpeakRequest | None:
        """The utterance being said (speak mode or the API's /speak), None when quiet."""
        return self.speaker.current if self.speaker is not None else None

    def start_speaking(self, path: str | Path, text: str | None = None) -> SpeakRequest:
        """Say `path` and gesture to it (`runtime.speak`), to its words too where `text` (its
        transcript) is given; needs a live run."""
        if self.speaker is None or self.words is None:
            raise ConfigError(None, "--speak", "speak mode needs a live run", "leave out --fast")
        layer = None if text is None else self.words.transcript_layer(Path(path), text, shown(Path(path).name))
        return self.speaker.start(path, layer)

    def start_saying(self, text: str, voice: str | None = None) -> SpeakRequest:
        """Synthesise `text`, say it and gesture to it and its words (`runtime.say`)."""
        if self.speaker is None or self.words is None:
            raise ConfigError(None, "--say", "say mode needs a live run", "leave out --fast")
        asked = time.monotonic()
        path, layer, synth_s = self.words.say(text, voice or self.say_voice)
        # The first part starts the sound; the preparer reads the file for the rest (runtime.say
        # removes it once a later say has replaced it).
        request = self.speaker.start(path, layer, first_part_s=FIRST_PART_S)
        log.info("say: synthesised in %.3f s, playing %.3f s after the request", synth_s, time.monotonic() - asked)
        return request

    def print_stats(self) -> None:
        print(f"stats: {built(self.stats, 'stats').snapshot().line()}", flush=True)

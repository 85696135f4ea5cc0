"""The daemon: wires source -> features+model -> retarget+safety+bus, runs, stops cleanly.

Threads, one job each: PortAudio's capture callback (into a ring buffer), `features+model`
(`FeaturesThread`, 20 fps poses into a bounded queue), `control` (`ControlLoop` on absolute
deadlines at the control rate), `monitor` (servo health, 1 Hz), the HTTP API, and the main
thread (signals, --stats, --duration, end of input). `--fast` runs the same stage objects in
one thread on a virtual clock, as fast as the CPU allows.

Stopping (SIGINT/SIGTERM, the API, --duration, end of the input file): the control loop blends
to rest through the safety layer (bounded time), then the bus switches torque off and closes;
--record is written last. Exit status 0.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.errors import AudioError, BusError, ConfigError
from gesture_robot.runtime.clocks import Clock, MonotonicClock, VirtualClock
from gesture_robot.runtime.control_loop import ControlLoop
from gesture_robot.runtime.latency import RuntimeStats
from gesture_robot.runtime.pipeline import FeaturesThread, GesturePipeline, PoseFrame
from gesture_robot.runtime.recorder import CommandRecorder
from gesture_robot.runtime.scheduler import DeadlineScheduler
from gesture_robot.runtime.signals import ShutdownRequest
from gesture_robot.runtime.watchdog import Watchdog

log = logging.getLogger(__name__)

#: Model frames the pose queue holds: 0.5 s at 20 fps; older poses are dropped, never queued up.
POSE_QUEUE_FRAMES = 10
#: Silence appended to an --input file so the lookahead flushes and the robot ends at rest.
FILE_TRAILING_SILENCE_S = 2.0


@dataclass
class DaemonOptions:
    """Everything the `run` command decides; defaults are config/default.toml's."""

    robot: str = "nao_sim"
    sim: bool = False
    port: str | None = None
    protocol: str | None = None          # default: the robot file's bus protocol
    baud: int | None = None              # default: the robot file's baud
    input_path: Path | None = None       # speech from a file instead of the microphone
    fast: bool = False                   # with input_path: as fast as possible
    speak_path: Path | None = None       # speak mode: play this file and gesture to it
    delay_audio: bool = False            # play the microphone to the speakers, delayed by the lookahead
    device: str | None = None            # microphone (name or index)
    output_device: str | None = None     # speakers for --speak / --delay-audio
    model_path: str | None = None
    amplitude: float = 1.0
    idle: str = "rest"
    rate_hz: float = 100.0
    block_seconds: float = 0.01
    vad_aggressiveness: int = 2
    silence_to_rest_seconds: float = 0.6
    model_stall_seconds: float = 0.2
    bus_stall_seconds: float = 0.5
    record_path: Path | None = None
    stats_every_s: float = 0.0
    duration_s: float | None = None
    api_host: str = "127.0.0.1"
    api_port: int = 0                    # 0: no API
    viewer: bool = True                  # with --sim: open the passive viewer when a display exists
    torch_threads: int = 1


def make_bus(options: DaemonOptions, robot: RobotDescription, period_s: float):
    """The bus the options name: MuJoCo for --sim, else Dynamixel or Feetech on --port."""
    if options.sim or (options.port is None and robot.bus.protocol == "mujoco"):
        from gesture_robot.sim.mujoco_bus import MujocoBus

        return MujocoBus(robot, control_period_s=period_s)
    if options.port is None:
        raise ConfigError(robot.path, "bus.protocol", f"robot '{robot.name}' needs a serial port",
                          "give --port /dev/ttyUSB0 (or --sim for the simulated robot)")
    protocol = options.protocol or robot.bus.protocol
    if protocol == "dynamixel":
        from gesture_robot.robot.dynamixel import DynamixelBus as bus_type
    elif protocol == "feetech":
        from gesture_robot.robot.feetech import FeetechBus as bus_type
    else:
        raise ConfigError(robot.path, "bus.protocol", f"protocol '{protocol}' cannot drive --port",
                          "use --protocol dynamixel or --protocol feetech, or a robot file for a servo bus")
    kwargs = {"baud": options.baud} if options.baud else {}
    return bus_type(robot, options.port, **kwargs)


def load_model(options: DaemonOptions):
    from gesture_robot.model import GestureModel, load_default_model

    if options.model_path:
        return GestureModel.load(options.model_path)
    return load_default_model()


def make_controller(robot: RobotDescription, period_s: float, initial_rad: np.ndarray,
                    options: DaemonOptions):
    from gesture_robot.control import GestureController

    return GestureController(robot, period_s, initial_rad, amplitude=options.amplitude,
                             idle=options.idle)


def make_retargeter(robot: RobotDescription, model):
    from gesture_robot.retarget import Retargeter, find_mapping

    return Retargeter(robot, find_mapping(model.joint_names))


@dataclass
class SpeakRequest:
    """An utterance to say: its samples and the poses computed for it with full lookahead."""

    path: Path
    angles_rad: np.ndarray        # (T, n_joints) retargeted at the model's fps
    speaking: np.ndarray          # (T,) speech activity per model frame
    fps: float
    player: object = None
    next_frame: int = 0


class Daemon:
    """Build with `Daemon(options)`, then `run()` (returns the exit status)."""

    def __init__(self, options: DaemonOptions):
        self.options = options
        self.period_s = 1.0 / options.rate_hz
        self.robot = load_robot("nao_sim" if options.sim and options.robot in ("", None) else options.robot)
        self.shutdown = ShutdownRequest()
        self.stop_features = threading.Event()
        self.poses: "queue.Queue[PoseFrame]" = queue.Queue(maxsize=POSE_QUEUE_FRAMES)
        self.model = None
        self.bus = None
        self.source = None
        self.control: ControlLoop | None = None
        self.stats: RuntimeStats | None = None
        self.recorder: CommandRecorder | None = None
        self.speak: SpeakRequest | None = None
        self._speak_lock = threading.Lock()
        self.api_server = None
        self.amplitude = options.amplitude

    def set_amplitude(self, amplitude: float) -> None:
        """Gesture amplitude around rest, 0..1.5 (the controller keeps every limit at any value)."""
        self.amplitude = amplitude
        self.controller.set_amplitude(amplitude)
        log.info("amplitude %.2f", amplitude)

    # -- building --
    def _open_bus(self) -> None:
        self.bus = make_bus(self.options, self.robot, self.period_s)
        self.bus.open()
        present = self.bus.read_positions()
        self.initial_rad = np.where(np.isfinite(present), present, self.robot.rest_pose)
        self.bus.enable_torque(True)

    def _make_source(self, clock: Clock):
        from gesture_robot.audio.sources import FileSource, MicrophoneSource

        o = self.options
        if o.input_path is not None:
            return FileSource(o.input_path, o.block_seconds, trailing_silence_s=FILE_TRAILING_SILENCE_S)
        delay = self.model.future_frames / self.model.fps if o.delay_audio else None
        return MicrophoneSource(o.device, self.model.recipe.sample_rate, o.block_seconds,
                                delay_output_s=delay, output_device=o.output_device)

    def _build_stages(self, clock: Clock) -> None:
        o = self.options
        import torch

        torch.set_num_threads(o.torch_threads)
        self.model = load_model(o)
        self.lookahead_s = self.model.future_frames / self.model.fps
        self.watchdog = Watchdog(clock, {"model": o.model_stall_seconds, "bus": o.bus_stall_seconds})
        self.stats = RuntimeStats(self.lookahead_s)
        self.retargeter = make_retargeter(self.robot, self.model)
        self._open_bus()
        self.controller = make_controller(self.robot, self.period_s, self.initial_rad, o)
        self.recorder = CommandRecorder(self.robot, self.period_s) if o.record_path else None
        present_every = 1 if self.robot.bus.protocol == "mujoco" or o.sim else 5
        self.control = ControlLoop(self.robot, self.bus, self.controller, self.retargeter, self.poses, clock,
                                   self.period_s, self.watchdog, self.stats, self.recorder,
                                   rest_reasons=self._rest_reasons, present_every=present_every,
                                   bus_stall_s=o.bus_stall_seconds)
        self.control.feeder = self._feed_speech

    def _rest_reasons(self) -> list[str]:
        if self.source is not None and self.source.lost:
            return ["microphone lost"]
        features = getattr(self, "features_thread", None)
        if features is not None and features.error is not None:
            return ["model stage failed"]
        return []

    # -- speak mode --
    def prepare_speech(self, path: str | Path) -> SpeakRequest:
        """Compute the gestures for a whole utterance ahead of playing it (full lookahead)."""
        from gesture_robot.audio.sources import load_speech_file
        from gesture_robot.audio.vad import SpeechActivity

        samples, rate = load_speech_file(path)
        positions = self.model.generate(samples, rate)
        angles = self.make_offline_retargeter().sequence(positions)
        activity = SpeechActivity(rate, self.options.vad_aggressiveness,
                                  silence_to_rest_seconds=self.options.silence_to_rest_seconds)
        hop = int(round(rate / self.model.fps))
        speaking = np.array([activity.push(samples[i * hop:(i + 1) * hop]) for i in range(angles.shape[0])])
        log.info("speech %s: %.1f s, %d gesture frames computed ahead", Path(path).name,
                 samples.size / rate, angles.shape[0])
        request = SpeakRequest(Path(path), angles, speaking, float(self.model.fps))
        request.samples, request.rate = samples, rate
        return request

    def make_offline_retargeter(self):
        return make_retargeter(self.robot, self.model)

    def start_speaking(self, path: str | Path) -> SpeakRequest:
        from gesture_robot.audio.sources import SpeechPlayer

        request = self.prepare_speech(path)
        request.player = SpeechPlayer(request.samples, request.rate, self.options.output_device)
        request.player.start()
        with self._speak_lock:
            if self.speak is not None and self.speak.player is not None:
                self.speak.player.stop()
            self.speak = request
        return request

    def _feed_speech(self, now_s: float) -> bool:
        """Called by the control loop each cycle; while speaking a file, hands the controller the
        pose of the moment the listener hears (one frame early: the controller interpolates
        towards each target over one frame). Returns True while speak mode owns the targets."""
        with self._speak_lock:
            request = self.speak
        if request is None:
            return False
        heard_s = request.player.position_s(time.monotonic())
        if request.player.finished:
            with self._speak_lock:
                self.speak = None
            log.info("finished speaking %s", request.path.name)
            return False
        if heard_s is None:
            return True
        due = min(int((heard_s + 1.0 / request.fps) * request.fps), request.angles_rad.shape[0])
        while request.next_frame < due:
            k = request.next_frame
            self.control.offer_target(request.angles_rad[k], bool(request.speaking[k]), float("nan"))
            request.next_frame += 1
        return True

    # -- running --
    def _start_api(self) -> None:
        if not self.options.api_port:
            return
        from gesture_robot.api.server import ControlApiServer

        self.api_server = ControlApiServer(self, self.options.api_host, self.options.api_port)
        self.api_server.start()

    def _start_viewer(self):
        if not (self.options.sim and self.options.viewer):
            return None
        from gesture_robot.sim.viewer import viewer_available

        ok, reason = viewer_available()
        if not ok:
            log.warning("--sim: %s", reason)
            return None
        import mujoco.viewer

        world = self.bus.world
        handle = mujoco.viewer.launch_passive(world.model, world.data)
        log.info("MuJoCo viewer open")
        return handle

    def _print_stats(self) -> None:
        print(f"stats: {self.stats.snapshot().line()}", flush=True)

    def _main_wait(self, control_thread: threading.Thread, viewer) -> None:
        """Main thread: until a signal, --duration, the end of the input, or the API says stop."""
        started = time.monotonic()
        next_stats = started + self.options.stats_every_s if self.options.stats_every_s else float("inf")
        while not self.shutdown.event.wait(0.05):
            now = time.monotonic()
            if now >= next_stats:
                self._print_stats()
                next_stats += self.options.stats_every_s
            if self.options.duration_s is not None and now - started >= self.options.duration_s:
                self.shutdown.request(f"--duration {self.options.duration_s:g} s reached")
            elif self.source is not None and self.source.finished and self.poses.empty() and self.speak is None:
                self.shutdown.request("end of the input")
            elif self.options.speak_path is not None and self.speak is None:
                self.shutdown.request("finished speaking")
            elif not control_thread.is_alive():
                self.shutdown.request("control loop ended")
            if viewer is not None:
                if viewer.is_running():
                    viewer.sync()
                else:
                    self.shutdown.request("viewer closed")

    def _control_thread(self, clock: Clock) -> threading.Thread:
        def loop() -> None:
            try:
                self.control.run(self.shutdown.event, DeadlineScheduler(clock, self.period_s))
            except Exception:
                log.exception("control loop failed")
                self.control_failed = True
        self.control_failed = False
        return threading.Thread(target=loop, name="control", daemon=True)

    def run(self) -> int:
        """Run until stopped; 0 on a clean stop (rest, torque off), else non-zero."""
        if self.options.fast:
            return self.run_fast()
        clock = MonotonicClock()
        self.shutdown.install()
        stop_monitor = threading.Event()
        try:
            self._build_stages(clock)
            if self.options.speak_path is None:
                self.source = self._make_source(clock)
                self.source.start()
                pipeline = GesturePipeline(self.model, self.source.sample_rate, self.options.vad_aggressiveness,
                                           self.options.silence_to_rest_seconds)
                self.features_thread = FeaturesThread(self.source, pipeline, self.poses, self.watchdog,
                                                      self.stop_features)
                self.features_thread.start()
            else:
                self.start_speaking(self.options.speak_path)
            from gesture_robot.runtime.monitor import HealthMonitor

            HealthMonitor(self.bus, stop_monitor).start()
            self._start_api()
            control_thread = self._control_thread(clock)
            control_thread.start()
            log.info("running: %s -> %s at %.0f Hz (lookahead %.0f ms)%s", self._source_name(),
                     type(self.bus).__name__, self.options.rate_hz, self.lookahead_s * 1e3,
                     "" if not self.options.api_port else f"; API on http://{self.options.api_host}:"
                                                          f"{self.api_server.port}")
            viewer = self._start_viewer()
            self._main_wait(control_thread, viewer)
            control_thread.join(timeout=10.0)
            if viewer is not None:
                viewer.close()
            if self.options.stats_every_s:
                self._print_stats()
            return 1 if getattr(self, "control_failed", False) else 0
        finally:
            stop_monitor.set()
            self._teardown()

    def _source_name(self) -> str:
        if self.options.speak_path is not None:
            return f"speaking {self.options.speak_path}"
        if self.options.input_path is not None:
            return f"file {self.options.input_path}"
        return f"microphone '{self.source.device.name}'"

    def _teardown(self) -> None:
        self.stop_features.set()
        if self.api_server is not None:
            self.api_server.stop()
        if self.speak is not None and self.speak.player is not None:
            self.speak.player.stop()
        if self.source is not None:
            self.source.stop()
        if self.bus is not None:
            try:
                self.bus.close()    # torque off, with retries
                log.info("torque off, bus closed")
            except Exception as exc:
                log.error("closing the bus failed: %s", exc)
        if self.recorder is not None and self.options.record_path is not None:
            self.recorder.save(self.options.record_path)
        self.shutdown.restore()

    # -- --fast: one thread, virtual time --
    def run_fast(self) -> int:
        """The whole pipeline as fast as possible on a virtual clock (needs --input)."""
        from gesture_robot.audio.sources import load_speech_file
        from tqdm import tqdm

        if self.options.input_path is None:
            raise ConfigError(None, "--fast", "--fast needs --input FILE", "add --input speech.wav")
        clock = VirtualClock()
        self.shutdown.install()
        try:
            self._build_stages(clock)
            samples, rate = load_speech_file(self.options.input_path)
            samples = np.concatenate([samples, np.zeros(int(FILE_TRAILING_SILENCE_S * rate), np.float32)])
            pipeline = GesturePipeline(self.model, rate, self.options.vad_aggressiveness,
                                       self.options.silence_to_rest_seconds)
            per_cycle = rate * self.period_s
            cycles = int(np.ceil(samples.size / per_cycle))
            if self.options.duration_s is not None:
                cycles = min(cycles, int(self.options.duration_s / self.period_s))
            self.watchdog.arm("bus")
            fed = 0
            for k in tqdm(range(cycles), desc="gesturing (fast)", unit="cycle", disable=None):
                if self.shutdown.event.is_set():
                    break
                upto = min(samples.size, int(round((k + 1) * per_cycle)))
                for pose in pipeline.push(samples[fed:upto], clock.now()):
                    self.poses.put(pose)
                fed = upto
                self.watchdog.beat("model")
                self.control.run_cycle(clock.now())
                clock.advance(self.period_s)
            self.control.force_rest = True
            for _ in range(int(4.0 / self.period_s)):
                self.control.run_cycle(clock.now())
                clock.advance(self.period_s)
                if self.control.at_rest():
                    break
            return 0
        finally:
            self._teardown()

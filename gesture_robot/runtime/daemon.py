"""The daemon: wires source -> features+model -> retarget+safety+bus, runs, stops cleanly.

Jobs, one each: the features+model process (`ModelProcess`: speech source, PortAudio capture
callback into a ring buffer, features, model, 20 fps poses through a pipe; a child process so
it never holds the control loop's GIL), `control` (`ControlLoop` on absolute deadlines at the
control rate: playout, retarget, safety, bus), `monitor` (servo health, 1 Hz), the HTTP API,
and the main thread (signals, --stats, --duration, end of input, viewer). `--fast` runs the
same stage objects in one thread on a virtual clock, as fast as the CPU allows.

Stopping (SIGINT, SIGTERM, SIGHUP and every other catchable signal that would end the process,
see `runtime.signals`; the API, --duration, the end of the input file): the control loop blends
to rest through the safety layer (bounded time), then the bus switches torque off and closes;
--record is written last. Exit status 0. A failed features/model process is restarted
(`ModelProcess.start_supervisor`) while the robot rests; it never outlives the daemon.
"""

from __future__ import annotations

import gc
import logging
import os
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gesture_robot.retarget.neutral import stored_neutral
from gesture_robot.runtime.api_records import ApiRecords
from gesture_robot.runtime.clocks import Clock, MonotonicClock, VirtualClock
from gesture_robot.runtime.daemon_control import DaemonControl
from gesture_robot.runtime.daemon_options import DaemonOptions, check_options, open_daemon_bus
from gesture_robot.runtime.daemon_parts import DaemonParts, built
from gesture_robot.runtime.daemon_sources import start_model_process, wire_live_speech
from gesture_robot.runtime.daemon_stop import TORQUE_NOT_CONFIRMED_STATUS, stop_parts
from gesture_robot.runtime.fast_run import load_fast_model, play_file_fast
from gesture_robot.runtime.latency import RuntimeStats
from gesture_robot.runtime.model_process import ModelProcess
from gesture_robot.runtime.preflight import check_rate_served, check_speech_files
from gesture_robot.runtime.recorder import CommandRecorder
from gesture_robot.runtime.scheduler import (
    HELPER_PRIORITY,
    DeadlineScheduler,
    current_thread_policy,
    raise_thread_priority,
    restore_thread_policy,
    shorten_gil_slices,
)
from gesture_robot.runtime.telemetry import Telemetry, hand_rows_of
from gesture_robot.runtime.watchdog import Watchdog
from gesture_robot.runtime.wiring import make_control_loop, make_controller, make_retargeter

if TYPE_CHECKING:
    from mujoco.viewer import Handle

#: Where the daemon's pieces live; imported from here by the command line, the bench and the tests.
__all__ = ["TORQUE_NOT_CONFIRMED_STATUS", "Daemon", "DaemonControl", "DaemonOptions", "open_daemon_bus"]

log = logging.getLogger(__name__)

#: How often the main thread looks at what it polls (the end of the input, a finished utterance),
#: s: with the viewer, its refresh (`viewer.sync`, 20 a second); without, a fifth of a second,
#: which no stop waits for (--duration and --stats are waited for to their moment, and the
#: control thread wakes this thread when it ends).
VIEWER_SYNC_S = 0.05
POLL_S = 0.2


class Daemon(DaemonParts):
    """Build with `Daemon(options)`, then `run()` (returns the exit status). The parts it builds
    and what the API may ask of them are `DaemonParts`; this class is the run: start, wait, stop."""

    def __init__(self, options: DaemonOptions):
        super().__init__(options.config, options.say_voice)
        self.options = options
        self._saved_policy: tuple[int, int] | None = None

    # -- building --
    def _open_bus(self) -> np.ndarray:
        """Open the bus and return where the robot is (rest pose where a joint did not report)."""
        bus = open_daemon_bus(self.options, self.robot, self.control_period_s)
        self.bus = bus  # only an opened bus is closed (torque off) at teardown
        present = bus.read_positions()
        bus.enable_torque(True)
        return np.where(np.isfinite(present), present, self.robot.rest_pose)

    def _build_control(
        self,
        clock: Clock,
        fps: float,
        lookahead_s: float,
        joint_names: tuple[str, ...],
        mean_pose: np.ndarray | None,
        dataset_neutral: Any,
        initial: np.ndarray,
    ) -> None:
        o = self.options
        self.stats = RuntimeStats(lookahead_s)
        self.fps = fps
        retargeter = self.retargeter = make_retargeter(self.robot, joint_names, mean_pose, dataset_neutral)
        self.joint_names, self.mean_pose, self.dataset_neutral = joint_names, mean_pose, dataset_neutral
        self.controller = make_controller(self.robot, self.config, initial, fps)
        self.recorder = CommandRecorder(self.robot, self.control_period_s, o.record_path) if o.record_path else None
        simulated = self.robot.bus.protocol == "mujoco" or o.sim
        if self.model_process is not None:
            wire_live_speech(self, o, self.model_process, clock)
        self.control = make_control_loop(
            self.robot,
            built(self.bus, "bus"),
            self.config,
            self.controller,
            self.retargeter,
            self.poses,
            clock,
            fps,
            built(self.watchdog, "watchdog"),
            self.stats,
            self.recorder,
            simulated,
            rest_reasons=self.rest_reasons,
            feeder=self.speaker,
        )
        if self.config.api.port:
            self.control.telemetry = Telemetry(
                len(self.robot.joints), self.control_period_s, fps, hand_rows_of(retargeter.mapping, joint_names)
            )
            self.api_records = ApiRecords(self.robot, self.control, self.stats, self.config.api.record_dir)

    # -- running live --
    def _bind_api(self) -> None:
        """Listen (not serve yet) before the bus opens: a bad host, a busy port or a missing token
        is found before any servo is stiff (`runtime.preflight`)."""
        if not self.config.api.port or self.options.fast:
            return
        from gesture_robot.api.server import ApiSettings, ControlApiServer

        api = self.config.api
        settings = ApiSettings(
            host=api.host,
            port=api.port,
            token=api.token,
            speak_dirs=tuple(Path(d).expanduser() for d in api.speak_dirs),
        )
        self.api_server = ControlApiServer(DaemonControl(self), settings)

    def _start_viewer(self) -> Handle | None:
        if not (self.options.sim and self.options.viewer):
            return None
        from gesture_robot.sim.viewer import viewer_available

        ok, reason = viewer_available()
        if not ok:
            log.warning("--sim: %s", reason)
            return None
        import mujoco.viewer

        world = getattr(self.bus, "world")  # noqa: B009 (only the MuJoCo bus has a world: --sim)
        handle = mujoco.viewer.launch_passive(world.model, world.data)
        log.info("MuJoCo viewer open (close it to stop)")
        return handle

    def _stop_reason(self, started_s: float, control_thread: threading.Thread) -> str | None:
        o = self.options
        if o.duration_s is not None and time.monotonic() - started_s >= o.duration_s:
            return f"--duration {o.duration_s:g} s reached"
        if not o.live_source and self.speak is None:
            return "finished speaking"
        if o.live_source and built(self.model_process, "model process").finished and self.poses.empty():
            return "end of the input"
        if not control_thread.is_alive():
            return "control loop ended"
        return None

    def _main_wait(self, control_thread: threading.Thread, viewer: Handle | None) -> None:
        """Main thread: until a signal, --duration, the end of the input, or the API says stop."""
        started = time.monotonic()
        every = self.config.logging.stats_every_seconds
        next_stats = started + every if every else float("inf")
        duration = self.options.duration_s
        ends = started + duration if duration is not None else float("inf")
        poll_s = VIEWER_SYNC_S if viewer is not None else POLL_S
        while not self.shutdown.event.wait(
            max(0.0, min(poll_s, next_stats - time.monotonic(), ends - time.monotonic()))
        ):
            if time.monotonic() >= next_stats:
                self.print_stats()
                next_stats += every
            reason = self._stop_reason(started, control_thread)
            if viewer is not None and not viewer.is_running():
                reason = "viewer closed"
            if reason:
                self.shutdown.request(reason)
            elif viewer is not None:
                viewer.sync()

    def _control_thread(self, clock: Clock) -> threading.Thread:
        control = built(self.control, "control loop")

        def loop() -> None:
            try:
                control.run(self.shutdown.event, DeadlineScheduler(clock, self.control_period_s))
            except Exception:
                log.exception("control loop failed")
                self.control_failed = True
            finally:
                if not self.shutdown.event.is_set():  # it ended on its own: the main thread stops at once
                    self.shutdown.request("control loop ended")

        return threading.Thread(target=loop, name="control", daemon=True)

    def run(self) -> int:
        """Run until stopped (live, or --fast on a virtual clock); 0 on a clean stop (rest,
        torque off), else non-zero. The set-up and the teardown are the same for both."""
        o = self.options
        check_options(o)
        clock: MonotonicClock | VirtualClock = VirtualClock() if o.fast else MonotonicClock()
        # The model's limit is set by its process once the model is known (`model_stall_limit_s`);
        # --fast computes the model in step: it cannot stall.
        self.watchdog = Watchdog(clock, {"bus": self.config.watchdog.bus_stall_seconds})
        self.shutdown.install()
        try:
            check_rate_served(self.robot, self.control_period_s, o.baud, simulated=o.sim)
            check_speech_files(o.input_path, o.speak_path)
            self._bind_api()
            initial = self._open_bus()  # then: a wrong or busy port fails before the model loads
            if isinstance(clock, VirtualClock):
                status = self._run_fast(clock, initial)
            else:
                status = self._run_live(clock, initial)
        finally:
            torque_off = self._teardown()
        return status if torque_off else TORQUE_NOT_CONFIRMED_STATUS

    def _run_live(self, clock: MonotonicClock, initial: np.ndarray) -> int:
        """Real time: the model process, the control thread, the monitor and the API, until stopped."""
        p = self.model_process = start_model_process(self, self.options)
        # After the model process is spawned (it loads time-shared, flat out, and raises itself to
        # MODEL_PRIORITY once it serves live audio), this thread and every thread it starts from
        # here on inherit a real-time policy.
        self._saved_policy = current_thread_policy()
        raise_thread_priority(HELPER_PRIORITY)
        shorten_gil_slices(self.control_period_s)
        self._build_control(clock, p.fps, p.lookahead_s, p.joint_names, p.mean_pose, p.dataset_neutral, initial)
        p.go()
        p.start_supervisor()
        if self.options.speak_path is not None:
            self.start_speaking(self.options.speak_path)
        if self.options.say_text is not None:
            self.start_saying(self.options.say_text)
        from gesture_robot.runtime.monitor import HealthMonitor

        self.monitor = HealthMonitor(built(self.bus, "bus"), self.shutdown.event)
        self.monitor.start()
        if self.api_server is not None:
            self.api_server.start()
        # Everything allocated so far lives until exit: freeze it out of the collector, so a
        # full collection (which stops every thread, the control loop too) stays short.
        gc.collect()
        gc.freeze()
        control_thread = self._control_thread(clock)
        control_thread.start()
        log.info(
            "running: %s -> %s at %.0f Hz (lookahead %.0f ms)%s",
            self._source_name(),
            type(self.bus).__name__,
            1.0 / self.control_period_s,
            p.lookahead_s * 1e3,
            f"; API on http://{self.config.api.host}:{self.api_server.port}" if self.api_server else "",
        )
        viewer = self._start_viewer()
        cpu0, wall0 = _cpu_seconds(p), time.monotonic()
        self._main_wait(control_thread, viewer)
        self.live_cpu_fraction = (_cpu_seconds(p) - cpu0) / max(1e-9, time.monotonic() - wall0)
        control_thread.join(timeout=10.0)
        if viewer is not None:
            viewer.close()
        if self.config.logging.stats_every_seconds:
            self.print_stats()
        return 1 if self.control_failed else 0

    def _source_name(self) -> str:
        if self.options.speak_path is not None:
            return f"speaking {self.options.speak_path}"
        if self.options.say_text is not None:
            return "saying a text"
        if self.options.input_path is not None:
            return f"file {self.options.input_path}"
        return f"microphone '{built(self.model_process, 'model process').source_name}'"

    def _teardown(self) -> bool:
        """Stop everything (`runtime.daemon_stop`), then give back what the run took: the
        collector, the thread's scheduling policy."""
        torque_off = stop_parts(self, self.options.record_path)
        gc.unfreeze()
        restore_thread_policy(self._saved_policy)
        return torque_off

    def _run_fast(self, clock: VirtualClock, initial: np.ndarray) -> int:
        """The whole pipeline in this thread as fast as the CPU allows, on the virtual clock."""
        model = load_fast_model(self.config)
        fps = float(model.fps)
        names, neutral = tuple(model.joint_names), stored_neutral(model.provenance)
        self._build_control(clock, fps, model.future_frames / fps, names, model.mean_pose, neutral, initial)
        play_file_fast(self, self.options, model, clock)
        return 0


def _cpu_seconds(process: ModelProcess | None) -> float:
    """CPU seconds used so far by this process and the model process (Linux /proc)."""
    total = time.process_time()
    if process is not None and process.pid is not None:
        try:
            fields = Path(f"/proc/{process.pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError):
            pass
    return total

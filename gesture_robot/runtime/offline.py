"""The runtime's own control loop, offline: a whole utterance known ahead, on a virtual clock.

`render` and `retarget --limited` do not wire a controller of their own: they hand every frame
of an utterance to the same `ControlLoop` the daemon runs (built by `runtime.wiring`), as speak
mode does, with frame k shown at k frame periods, and step it on a `VirtualClock` one control period
at a time, as `--fast` does. So the commands in a video or a limited-commands file are the
commands the daemon would send for that speech: same homing, interpolation, speech blending,
amplitude, idle and limits.
"""

from __future__ import annotations

import math
import queue
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from gesture_robot.config import DaemonConfig
from gesture_robot.description import RobotDescription
from gesture_robot.robot.bus import ServoBus
from gesture_robot.runtime.clocks import VirtualClock
from gesture_robot.runtime.latency import RuntimeStats
from gesture_robot.runtime.watchdog import Watchdog
from gesture_robot.runtime.wiring import make_control_loop, make_controller, make_retargeter


@dataclass(frozen=True)
class Utterance:
    """What the model made of a whole speech file, in robot terms."""

    angles_rad: np.ndarray  # (T, n_joints) retargeted, robot joint order, at `fps`
    speaking: np.ndarray  # (T,) bool: speech activity per model frame
    fps: float
    joint_names: tuple[str, ...]  # the model's skeleton joints (for the loop's retargeter)
    mean_pose: np.ndarray | None = None  # (J, 3) the model's training mean pose (that retargeter's neutral)
    dataset_neutral: Any = None  # the skeleton neutral the model's checkpoint stores, before the mean pose's


class OfflinePlayer:
    """`ControlLoop` + `VirtualClock` for one utterance on `bus` (already open).

    `cycles(duration_s)` runs the loop and yields `(cycle, end_s)` after each cycle, `end_s`
    being the virtual time the cycle's period ends at (a renderer draws the frames due by then);
    `loop.last_commanded` is what that cycle sent, `loop.speaking` the speech state it acted on.
    """

    def __init__(
        self,
        robot: RobotDescription,
        bus: ServoBus,
        config: DaemonConfig,
        utterance: Utterance,
        initial_rad: np.ndarray,
        simulated: bool,
    ):
        self.control_period_s = config.control.control_period_s
        self.clock = VirtualClock()
        watchdog = Watchdog(self.clock, {"bus": config.watchdog.bus_stall_seconds})
        controller = make_controller(robot, config, initial_rad, utterance.fps)
        self.loop = make_control_loop(
            robot,
            bus,
            config,
            controller,
            make_retargeter(robot, utterance.joint_names, utterance.mean_pose, utterance.dataset_neutral),
            queue.Queue(),
            self.clock,
            utterance.fps,
            watchdog,
            RuntimeStats(0.0),
            None,
            simulated,
        )
        # Frame k is shown at k frame periods (the spacing GestureController.push_frames uses).
        for k, angles in enumerate(utterance.angles_rad):
            self.loop.offer_target(angles, bool(utterance.speaking[k]), float("nan"), k * (1.0 / utterance.fps))
        watchdog.arm("bus")

    def cycle_count(self, duration_s: float) -> int:
        """Control cycles that cover `duration_s` (the last one may end past it)."""
        return int(math.ceil(duration_s / self.control_period_s - 1e-9))  # 1e-9: float round-off

    def cycles(self, duration_s: float) -> Iterator[tuple[int, float]]:
        # Cycle k runs at exactly k * period (not a running sum of periods, whose round-off would
        # move frame boundaries by an ulp from one tool to the next); the clock follows.
        for cycle in range(self.cycle_count(duration_s)):
            self.loop.run_cycle(cycle * self.control_period_s)
            end_s = (cycle + 1) * self.control_period_s
            self.clock.advance(end_s - self.clock.now())
            yield cycle, end_s

    def commands(self, duration_s: float) -> np.ndarray:
        """(cycles, n_joints) rad: every command of `duration_s`, in order."""
        return np.array([self.loop.last_commanded.copy() for _ in self.cycles(duration_s)])

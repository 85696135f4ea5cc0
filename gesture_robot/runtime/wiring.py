"""How the retarget + safety + bus stage is put together, once for every caller.

The daemon (live and --fast) and the offline tools (`render`, `retarget --limited`, through
`runtime.offline`) build their controller, retargeter and `ControlLoop` here, so a video or a
limited-commands file shows exactly what the daemon would command.
"""

from __future__ import annotations

import queue
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from gesture_robot.config import DaemonConfig
from gesture_robot.description import RobotDescription
from gesture_robot.robot.bus import ServoBus
from gesture_robot.runtime.clocks import Clock
from gesture_robot.runtime.control_loop import ControlLoop, TargetFeeder
from gesture_robot.runtime.latency import RuntimeStats
from gesture_robot.runtime.recorder import CommandRecorder
from gesture_robot.runtime.watchdog import Watchdog

if TYPE_CHECKING:
    from gesture_robot.control import GestureController
    from gesture_robot.retarget import Retargeter
    from gesture_robot.runtime.pipeline import PoseFrame

#: A serial bus's present positions are read this often (a read costs wire time that the
#: cycle's goal write needs more); the simulated bus is read every cycle (a read is free).
SERIAL_PRESENT_READ_EVERY_S = 0.05


def make_controller(
    robot: RobotDescription, config: DaemonConfig, initial_rad: np.ndarray, frame_fps: float
) -> "GestureController":
    """The controller at the configured period, amplitude and idle, for the model's frame rate;
    idle "breathe" sways gently around rest in silence (it rests on faults)."""
    from gesture_robot.control import GestureController

    control = config.control
    return GestureController(
        robot,
        control.control_period_s,
        initial_rad,
        amplitude=control.amplitude,
        frame_fps=frame_fps,
        idle=control.idle,
    )


def make_retargeter(
    robot: RobotDescription, joint_names: tuple[str, ...], mean_pose: np.ndarray | None, dataset_neutral: Any = None
) -> "Retargeter":
    """The retargeter for the model's skeleton: its neutral is `dataset_neutral`, the table the model's
    checkpoint stores (`neutral.stored_neutral`), else the mapping's, else from `mean_pose` (J, 3), the
    model's training mean (`Retargeter.for_skeleton` says why in that order)."""
    from gesture_robot.retarget import Retargeter

    return Retargeter.for_skeleton(robot, joint_names, neutral_pose=mean_pose, dataset_neutral=dataset_neutral)


def make_control_loop(
    robot: RobotDescription,
    bus: ServoBus,
    config: DaemonConfig,
    controller: "GestureController",
    retargeter: "Retargeter",
    poses: "queue.Queue[PoseFrame]",
    clock: Clock,
    frame_fps: float,
    watchdog: Watchdog,
    stats: RuntimeStats,
    recorder: CommandRecorder | None,
    simulated: bool,
    rest_reasons: Callable[[], list[str]] | None = None,
    feeder: TargetFeeder | None = None,
) -> ControlLoop:
    """The `ControlLoop` for `bus` (`simulated`: a MuJoCo bus, read every cycle; `feeder`: speak mode)."""
    return ControlLoop(
        robot,
        bus,
        controller,
        retargeter,
        poses,
        clock,
        frame_fps,
        watchdog,
        stats,
        recorder,
        rest_reasons=rest_reasons,
        feeder=feeder,
        present_read_every_s=0.0 if simulated else SERIAL_PRESENT_READ_EVERY_S,
        bus_stall_s=config.watchdog.bus_stall_seconds,
        stop_bus_wait_s=config.control.stop_bus_wait_seconds,
        align_to_poses=config.control.align_to_poses,
    )

"""Bench area `control`: the daemon's control cycle, 14 joints, as its loop runs it.

The control loop (`runtime.control_loop.ControlLoop`) retargets a model frame in the cycle it falls
due, 20 fps, and steps the `GestureController` (interpolation, speech blend, `MotionLimiter`: Ruckig +
guard) in every cycle, 100 Hz by default: at that rate one cycle in five retargets. Figures (median
and p99, ms): one retargeting frame (the generic solve + soft limits), one controller step, and the
cycle as the daemon runs it (goal: median <= 0.2 ms), with the cycles that retarget apart (the
cycle's worst case, one frame period in five). The motion is a synthetic gesturing skeleton
(NAO-like FK of slow sinusoids on every joint, in centimetres, on the Trinity skeleton), so no model
or data file is needed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from gesture_robot.bench import BenchOptions, BenchRow, Goal
from gesture_robot.control import GestureController
from gesture_robot.description import NAO_JOINTS, Kinematics, load_robot
from gesture_robot.retarget import MAPPINGS, NAO_ANGLE_NAMES, TRINITY46_JOINT_NAMES, Retargeter, nao_skeleton_positions

AREA = "control"
GOAL_MS = 0.2
#: The model's frame rate, at which the daemon retargets (the paper's 20 fps).
FRAME_FPS = 20.0


def gesturing_skeleton(kinematics: Kinematics, frames: int, fps: float = FRAME_FPS) -> np.ndarray:
    """(frames, 46, 3) Trinity-skeleton positions (cm, Y up, facing -Z) of every joint swinging."""
    low = np.array([NAO_JOINTS[n].min_rad for n in NAO_ANGLE_NAMES])
    high = np.array([NAO_JOINTS[n].max_rad for n in NAO_ANGLE_NAMES])
    middle, swing = 0.5 * (low + high), 0.25 * (high - low)
    swing[NAO_ANGLE_NAMES.index("HeadYaw")] = 0.5
    phases = np.linspace(0.0, 2 * np.pi, len(NAO_ANGLE_NAMES), endpoint=False)
    torso_to_trinity = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    t = np.arange(frames) / fps
    return np.array(
        [
            nao_skeleton_positions(
                middle + swing * np.sin(2 * np.pi * 0.6 * tk + phases),
                TRINITY46_JOINT_NAMES,
                MAPPINGS["trinity46"],
                kinematics,
            )
            @ torso_to_trinity
            * 100.0
            for tk in t
        ]
    )


def _percentiles_ms(seconds: list[float]) -> tuple[float, float]:
    values = np.array(seconds) * 1e3
    return float(np.median(values)), float(np.percentile(values, 99))


@dataclass
class CycleTimes:
    """Per control cycle of `daemon_cycles`: seconds spent, and whether it retargeted a frame."""

    retarget_s: list[float] = field(default_factory=list)  # one per retargeted frame
    step_s: list[float] = field(default_factory=list)  # the controller step, every cycle
    cycle_s: list[float] = field(default_factory=list)  # both, every cycle
    retargeted: list[bool] = field(default_factory=list)


def daemon_cycles(retargeter: Retargeter, controller: GestureController, poses: np.ndarray, cycles: int) -> CycleTimes:
    """Run `cycles` control cycles as the daemon's loop does: a pose retargeted and pushed in the
    cycle it falls due (every `frame period / control period` cycles, shown one frame later, as the
    loop's lead), the controller stepped in every cycle, on a virtual clock."""
    period_s = controller.control_period_s
    every = max(1, round(1.0 / (FRAME_FPS * period_s)))
    times = CycleTimes()
    clock = time.perf_counter
    for k in tqdm(range(cycles), desc="bench control", unit="cycle", leave=False, disable=cycles <= 400):
        now_s = k * period_s
        started = clock()
        due = k % every == 0
        if due:
            controller.push_frame(retargeter.frame(poses[(k // every) % poses.shape[0]]), now_s + every * period_s)
        stepping = clock()
        controller.step(now_s)
        done = clock()
        if due:
            times.retarget_s.append(stepping - started)
        times.step_s.append(done - stepping)
        times.cycle_s.append(done - started)
        times.retargeted.append(due)
    return times


def run(options: BenchOptions) -> list[BenchRow]:
    robot = load_robot(options.robot)
    cycles = 400 if options.quick else 6_000
    poses = gesturing_skeleton(robot.kinematics, 400)
    retargeter = Retargeter(robot, MAPPINGS["trinity46"])
    controller = GestureController(robot, options.control_period_s, robot.rest_pose, frame_fps=FRAME_FPS)
    controller.set_speaking(True)
    times = daemon_cycles(retargeter, controller, poses, cycles)
    rate_hz = 1.0 / options.control_period_s
    retargeting = np.array(times.retargeted)
    cycle_s = np.array(times.cycle_s)
    rows = []
    for label, samples in (("retarget one frame", times.retarget_s), ("controller step", times.step_s)):
        median, p99 = _percentiles_ms(samples)
        rows += [
            BenchRow(AREA, f"{label} median", median, "ms", note=f"{len(robot.joints)} joints"),
            BenchRow(AREA, f"{label} p99", p99, "ms"),
        ]
    median, p99 = _percentiles_ms(list(cycle_s))
    rows += [
        BenchRow.judged(
            AREA,
            "retarget + limiter per cycle median",
            median,
            "ms",
            Goal(GOAL_MS, "ms"),
            f"{cycles} cycles at {rate_hz:g} Hz, {int(retargeting.sum())} retarget a {FRAME_FPS:g} fps frame, "
            f"{len(robot.joints)} joints, robot {options.robot}",
        ),
        BenchRow(AREA, "retarget + limiter per cycle p99", p99, "ms"),
        BenchRow(
            AREA,
            "a cycle that retargets, median",
            _percentiles_ms(list(cycle_s[retargeting]))[0],
            "ms",
            note=f"{retargeting.mean():.2f} of the cycles: the retargeting frame plus the step",
        ),
        BenchRow(
            AREA,
            "limiter guard corrections",
            float(controller.limiter.stats.guard_corrections),
            "joint-cycles",
            note="0 expected: the planner keeps inside the limits",
        ),
    ]
    return rows

"""Bench area `control`: retargeting + safety layer cost per control cycle, 14 joints.

Figures (median and p99, ms): one retargeting frame (analytic IK + soft limits), one
`MotionLimiter.update` (Ruckig + guard), and both together as one control cycle (goal: median
<= 0.2 ms). The motion is a synthetic gesturing skeleton (NAO-like FK of slow
sinusoids on every joint, in centimetres, on the Trinity skeleton), so no model or data file
is needed. In the daemon a retargeting frame comes at 20 fps and the limiter runs at the control
rate, so "both together" is the worst cycle, not the average one.
"""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from gesture_robot.bench import BenchOptions, BenchRow
from gesture_robot.control import MotionLimiter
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


def run(options: BenchOptions) -> list[BenchRow]:
    robot = load_robot(options.robot)
    cycles = 400 if options.quick else 6_000  # one pass / 15 passes over the 400 poses
    poses = gesturing_skeleton(robot.kinematics, 400)
    retargeter = Retargeter(robot, MAPPINGS["trinity46"])
    limiter = MotionLimiter(robot, options.control_period_s)
    retarget_s, limiter_s, cycle_s = [], [], []
    clock = time.perf_counter
    for k in tqdm(range(cycles), desc="bench control", unit="cycle", leave=False, disable=options.quick):
        started = clock()
        angles = retargeter.frame(poses[k % poses.shape[0]])
        middle = clock()
        limiter.update(angles)
        done = clock()
        retarget_s.append(middle - started)
        limiter_s.append(done - middle)
        cycle_s.append(done - started)
    rate_hz = 1.0 / options.control_period_s
    retarget_share = FRAME_FPS * options.control_period_s  # cycles that retarget a new frame
    rows = []
    for label, samples in (("retarget one frame", retarget_s), ("limiter update", limiter_s)):
        median, p99 = _percentiles_ms(samples)
        rows += [
            BenchRow(AREA, f"{label} median", median, "ms", note=f"{len(robot.joints)} joints"),
            BenchRow(AREA, f"{label} p99", p99, "ms"),
        ]
    median, p99 = _percentiles_ms(cycle_s)
    rows += [
        BenchRow(
            AREA,
            "retarget + limiter per cycle median",
            median,
            "ms",
            f"<= {GOAL_MS} ms",
            median <= GOAL_MS,
            f"{cycles} cycles, {len(robot.joints)} joints, robot {options.robot}",
        ),
        BenchRow(AREA, "retarget + limiter per cycle p99", p99, "ms"),
        BenchRow(
            AREA,
            f"typical cycle, retarget at {FRAME_FPS:g} fps of {rate_hz:g} Hz",
            float(np.median(limiter_s) * 1e3 + np.median(retarget_s) * 1e3 * retarget_share),
            "ms",
            note=f"limiter median + {retarget_share:.2f} of the retarget median: the daemon's loop",
        ),
        BenchRow(
            AREA,
            "limiter guard corrections",
            float(limiter.stats.guard_corrections),
            "joint-cycles",
            note="0 expected: the planner keeps inside the limits",
        ),
    ]
    return rows

"""Simulation speed: MuJoCo physics vs real time without rendering, and ms per 640x480 frame.

Goals: the simulation runs >= 20x faster than real time without
rendering; rendering takes <= 20 ms per 640x480 frame on this CPU (software GL here: Mesa
llvmpipe through EGL). The physics is driven the way the daemon drives it: a jerk-limited
gesture trajectory through `MujocoBus.write_goals` at the daemon's control rate (one control
period per write).
"""

from __future__ import annotations

import logging
import time

import numpy as np
from tqdm import tqdm

from gesture_robot.bench import BenchOptions, BenchRow, Goal
from gesture_robot.description import RobotDescription, load_robot

log = logging.getLogger(__name__)

AREA = "sim"
#: A new random stroke target this often (s).
STROKE_EVERY_S = 0.5
#: Simulated time between two rendered frames (s): a 25 fps video's.
FRAME_EVERY_S = 0.04
REAL_TIME_GOAL = 20.0  # simulation >= 20x real time without rendering
FRAME_GOAL_MS = 20.0  # <= 20 ms per 640x480 frame


def gesture_goals(robot: RobotDescription, seconds: float, control_period_s: float, seed: int = 0) -> np.ndarray:
    """(cycles, n) rad: limited strokes of +-0.5 rad around rest every STROKE_EVERY_S, one row
    per control period."""
    from gesture_robot.control import MotionLimiter

    rng = np.random.default_rng(seed)
    limiter = MotionLimiter(robot, control_period_s, robot.rest_pose)
    cycles = int(seconds / control_period_s)
    stroke_cycles = max(1, int(round(STROKE_EVERY_S / control_period_s)))
    goals = np.zeros((cycles, len(robot.joints)))
    target = robot.rest_pose
    for cycle in range(cycles):
        if cycle % stroke_cycles == 0:
            target = np.clip(robot.rest_pose + rng.uniform(-0.5, 0.5, len(robot.joints)), robot.pos_min, robot.pos_max)
        goals[cycle] = limiter.update(target).position
    return goals


def real_time_factor(robot: RobotDescription, seconds: float, control_period_s: float) -> tuple[float, float]:
    """(simulated s per wall s, wall µs per physics step) over `seconds` of simulated gestures."""
    from gesture_robot.sim.mujoco_bus import MujocoBus

    goals = gesture_goals(robot, seconds, control_period_s)
    with MujocoBus(robot, control_period_s=control_period_s) as bus:
        bus.enable_torque(True)
        steps_before = round(bus.world.time_s / bus.world.timestep_s)
        started = time.perf_counter()
        for goal in tqdm(goals, desc="sim: physics", unit="cycle", leave=False):
            bus.write_goals(goal)
            bus.read_positions()
        wall_s = time.perf_counter() - started
        steps = round(bus.world.time_s / bus.world.timestep_s) - steps_before
    return goals.shape[0] * control_period_s / wall_s, 1e6 * wall_s / max(steps, 1)


def frame_ms(robot: RobotDescription, frames: int, camera: str, control_period_s: float) -> tuple[float, float]:
    """(median, p95) ms to draw and read back one 640x480 frame while the arms move."""
    from gesture_robot.sim.world import SimWorld

    goals = gesture_goals(robot, frames * FRAME_EVERY_S, control_period_s)
    cycles_per_frame = max(1, int(round(FRAME_EVERY_S / control_period_s)))
    with SimWorld(robot) as world:
        world.render(camera)  # first frame: GL context and textures, not counted
        costs = []
        for i in tqdm(range(frames), desc=f"sim: render {camera}", unit="frame", leave=False):
            world.set_targets(goals[min(cycles_per_frame * i, goals.shape[0] - 1)])
            world.step(FRAME_EVERY_S)
            started = time.perf_counter()
            world.render(camera)
            costs.append(1e3 * (time.perf_counter() - started))
    return float(np.median(costs)), float(np.percentile(costs, 95))


def run(options: BenchOptions) -> list[BenchRow]:
    robot = load_robot("nao_sim")
    seconds = 3.0 if options.quick else 20.0
    frames = 5 if options.quick else 60
    factor, step_us = real_time_factor(robot, seconds, options.control_period_s)
    rows = [
        BenchRow.judged(
            AREA,
            f"simulation speed, no rendering ({1.0 / options.control_period_s:g} Hz MujocoBus)",
            factor,
            "x real time",
            Goal(REAL_TIME_GOAL, "x", at_least=True),
            f"{seconds:g} s of gestures, 14 joints",
        ),
        BenchRow(AREA, "physics step (2 ms timestep) incl. bus overhead", step_us, "us"),
    ]
    for camera in ("front", "three_quarter"):
        median, p95 = frame_ms(robot, frames, camera, options.control_period_s)
        rows.append(
            BenchRow.judged(
                AREA,
                f"render 640x480 frame, {camera} (median)",
                median,
                "ms",
                Goal(FRAME_GOAL_MS, "ms"),
                f"p95 {p95:.1f} ms, {frames} frames",
            )
        )
    return rows

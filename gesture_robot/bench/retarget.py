"""Bench area `retarget`: the generic retargeting's cost per model frame on every shipped robot.

One `Retargeter.frame` per 20 fps model frame: the human's directions matched by damped least
squares on the robot's own model (`retarget/chain_solver.py`), warm-started, then the soft
limits. Goal (issue 20): at most 1 ms per frame for two 4-DOF arms and a head. The motion is the
control bench's synthetic gesturing skeleton (Trinity joints, cm), so no model or data is needed.
CPU time of the thread is given beside the wall time: on a shared machine the wall time also
counts the other processes' turns.
"""

from __future__ import annotations

import time

import numpy as np

from gesture_robot.bench import BenchOptions, BenchRow, Goal
from gesture_robot.bench.control import gesturing_skeleton
from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.paths import robots_dir
from gesture_robot.retarget import MAPPINGS, Retargeter

AREA = "retarget"
GOAL_MS = 1.0


def shipped_bodies() -> list[str]:
    """One shipped robot file per body model (the first by name), so each body is measured once."""
    seen: dict[str, str] = {}
    for path in sorted(robots_dir().glob("*.toml")):
        seen.setdefault(str(load_robot(path).model_path), path.stem)
    return sorted(seen.values())


def _chain_sizes(robot: RobotDescription) -> str:
    return ", ".join(f"{name} {len(joints)}" for name, joints in robot.chains.items())


def run(options: BenchOptions) -> list[BenchRow]:
    frames = 100 if options.quick else 1_200  # 3 passes over the 400 poses
    poses = gesturing_skeleton(load_robot("nao_sim").kinematics, 400)
    rows = []
    for name in shipped_bodies():
        robot = load_robot(name)
        retargeter = Retargeter(robot, MAPPINGS["trinity46"])
        wall, cpu = [], []
        for k in range(frames):
            started, started_cpu = time.perf_counter(), time.thread_time()
            retargeter.frame(poses[k % poses.shape[0]])
            cpu.append(time.thread_time() - started_cpu)
            wall.append(time.perf_counter() - started)
        cpu_ms, wall_ms = 1e3 * float(np.median(cpu)), 1e3 * float(np.median(wall))
        rows += [
            BenchRow.judged(
                AREA,
                f"{name}: one frame, CPU median",
                cpu_ms,
                "ms",
                Goal(GOAL_MS, "ms"),
                f"chains: {_chain_sizes(robot)}; {frames} frames",
            ),
            BenchRow(AREA, f"{name}: one frame, wall median", wall_ms, "ms"),
            BenchRow(AREA, f"{name}: one frame, wall p99", 1e3 * float(np.percentile(wall, 99)), "ms"),
        ]
    return rows

"""`gesture-robot retarget MOTION.npz --robot ROBOT -o ANGLES.npz [--plot OUT.png]`."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from gesture_robot.config import DaemonConfig
    from gesture_robot.description import RobotDescription

log = logging.getLogger(__name__)

DESCRIPTION = """\
Turn 3D joint positions (as written by `gesture-robot generate`) into the robot's joint angles:
analytic inverse kinematics in the speaker's torso frame (directions only, so units and body
size do not matter), then each angle is fitted into the robot's range with the per-joint gain,
offset and soft margin of the robot file. Writes an .npz with
  angles        (frames, joints) rad, robot joint order, inside the robot's limits
  human_angles  (frames, joints) rad, the raw IK angles before fitting
  joint_names, fps, pos_min, pos_max, robot, mapping
and with --limited also what the safety layer would command at the control rate (speech
assumed throughout, starting at the rest pose):
  commanded     (cycles, joints) rad at control_rate_hz, inside every position, velocity,
                acceleration and jerk limit of the robot file"""

EPILOG = """\
examples:
  gesture-robot retarget gestures.npz --robot nao_sim -o angles.npz
  gesture-robot retarget gestures.npz --robot robots/my_robot.toml -o a.npz --plot a.png
  gesture-robot retarget mocap.npz --robot nao_dynamixel --mapping takeuchi64 -o a.npz
  gesture-robot retarget gestures.npz -o a.npz --limited --plot a.png   also the limited commands
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from gesture_robot.retarget.mapping import MAPPINGS
    from gesture_robot.vendors import SIMULATED_ROBOT

    parser.add_argument("motion", type=Path, metavar="MOTION.npz", help="output of `gesture-robot generate`")
    parser.add_argument(
        "--robot",
        default=SIMULATED_ROBOT,
        metavar="ROBOT",
        help=f"robot file: a name in robots/ or a path (default: {SIMULATED_ROBOT})",
    )
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="ANGLES.npz", help="where to write")
    parser.add_argument(
        "--mapping",
        choices=sorted(MAPPINGS),
        default=None,
        help="skeleton mapping (default: found from the joint names)",
    )
    parser.add_argument("--plot", type=Path, metavar="OUT.png", help="also draw every joint's trace with its limits")
    parser.add_argument(
        "--limited",
        action="store_true",
        help="also run the angles through the safety layer (GestureController) and save the commands",
    )
    parser.add_argument(
        "--control-rate",
        type=float,
        metavar="HZ",
        help="control rate for --limited (default: config [control] rate_hz, as the daemon)",
    )
    parser.add_argument("--config", type=Path, help="a TOML file overriding config/default.toml, as for `run`")


def run(args: argparse.Namespace) -> int:
    from gesture_robot.config import load_config
    from gesture_robot.description import load_robot
    from gesture_robot.errors import ConfigError
    from gesture_robot.retarget import Retargeter
    from gesture_robot.retarget.motion_file import JointTraces, load_motion, save_angles
    from gesture_robot.retarget.neutral_fit import neutral_from_motion

    if args.output.suffix != ".npz":
        raise ConfigError(None, "--output", f"{args.output} does not end in .npz", "name the output ANGLES.npz")
    config = load_config(args.config, {"control.rate_hz": args.control_rate}, {"control.rate_hz": "--control-rate"})
    control_period_s = config.control.control_period_s
    robot = load_robot(args.robot)
    motion = load_motion(args.motion)
    retargeter = Retargeter.for_skeleton(robot, motion.joint_names, args.mapping)
    if retargeter.mapping.neutral is None:
        # No dataset neutral shipped for this skeleton: the motion's own statistics give it (a mocap take's
        # usual lean and head tilt become the robot's rest, retarget/neutral.py).
        neutral = neutral_from_motion(retargeter.mapping, motion.positions, f"{args.motion.name} itself")
        retargeter = Retargeter(robot, retargeter.mapping.with_neutral(neutral))
        print(f"skeleton '{retargeter.mapping.name}' has no [neutral]: calibrated from {args.motion.name} itself")
    angles, human = retargeter.sequence(motion.positions)
    commanded = limited_commands(robot, config, angles, motion.fps, motion.joint_names) if args.limited else None
    traces = JointTraces(
        angles, human, robot.joint_names, motion.fps, robot.pos_min, robot.pos_max, commanded, control_period_s
    )
    save_angles(args.output, traces, robot.name, retargeter.mapping.name)
    margin = np.minimum(angles - robot.pos_min, robot.pos_max - angles).min(axis=0)
    print(
        f"wrote {args.output}: {angles.shape[0]} frames x {angles.shape[1]} joints "
        f"(mapping {retargeter.mapping.name}, robot {robot.name}); closest approach to a limit "
        f"{margin.min():.3f} rad ({robot.joint_names[int(np.argmin(margin))]})"
    )
    if args.plot:
        from gesture_robot.retarget.plot import plot_joint_traces

        title = f"{args.motion.name} on {robot.name}"
        plot_joint_traces(args.plot, traces, title=title)
        print(f"wrote {args.plot}")
    return 0


def limited_commands(
    robot: RobotDescription, config: DaemonConfig, angles: np.ndarray, fps: float, joint_names: tuple[str, ...]
) -> np.ndarray:
    """(cycles, n) commands the daemon's control loop sends for `angles` (T, n) at `fps`, speech
    on throughout, from rest: the runtime's ControlLoop on a virtual clock, on the simulated bus."""
    from gesture_robot.runtime.offline import OfflinePlayer, Utterance
    from gesture_robot.sim.mujoco_bus import MujocoBus

    utterance = Utterance(angles, np.ones(angles.shape[0], dtype=bool), fps, tuple(joint_names))
    with MujocoBus(robot, control_period_s=config.control.control_period_s) as bus:
        player = OfflinePlayer(robot, bus, config, utterance, robot.rest_pose, simulated=True)
        return player.commands(angles.shape[0] / fps)

#!/usr/bin/env python3
"""Print a skeleton mapping's `[neutral]` table from a dataset's own motion (retarget/neutral.py).

    python3 tools/skeleton_neutral.py DATASET/trn/bvh/*.bvh --source "GENEA 2022 trn, 292 takes"
    python3 tools/skeleton_neutral.py MOTION.npz ... --mean-pose mean_pose.npy --source "..."

Motion files are BVH takes or MOTION.npz files (`gesture-robot generate`), all of one skeleton;
the mapping is found from their joint names (as the retargeter finds it). `--mean-pose` takes the
neutral lean and head tilt from a dataset's mean pose ((J, 3) or (3J,) .npy, in the joint order of
the motion files) and only the head's spread and the limbs' reach (`[neutral.limbs]`) from the
motion. Paste the output into gesture_robot/retarget/mappings/NAME.toml.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def _motion(path: Path) -> tuple[np.ndarray, tuple[str, ...]]:
    if path.suffix.lower() == ".bvh":
        from gesture_robot.motion.bvh import parse_bvh

        take = parse_bvh(path)
        return take.global_positions(), take.joint_names
    from gesture_robot.retarget.motion_file import load_motion

    motion = load_motion(path)
    return motion.positions, motion.joint_names


def main(argv: list[str] | None = None) -> int:
    from dataclasses import replace

    from gesture_robot.errors import GestureRobotError
    from gesture_robot.retarget import find_mapping
    from gesture_robot.retarget.neutral_fit import limb_spreads, neutral_from_motion

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("motion", type=Path, nargs="+", help="BVH takes or MOTION.npz files of one skeleton")
    parser.add_argument("--source", required=True, help="where the motion comes from (written into the table)")
    parser.add_argument("--mean-pose", type=Path, help="a dataset's mean pose (.npy) for the lean and head tilt")
    args = parser.parse_args(argv)
    try:
        takes = [_motion(path) for path in args.motion]
        names = takes[0][1]
        if any(t[1] != names for t in takes):
            print("the motion files are not all of one skeleton (their joint names differ)", file=sys.stderr)
            return 2
        mapping = find_mapping(names)
        positions = np.concatenate([t[0] for t in takes])
        neutral = neutral_from_motion(mapping, positions, args.source)
        if args.mean_pose is not None:
            mean = np.load(args.mean_pose).reshape(1, len(names), 3)
            posed = neutral_from_motion(mapping, mean, args.source, spread=False)
            # The limbs are read in the torso frame that lean sets upright, as the retargeter will read them.
            limbs = limb_spreads(mapping, positions, posed.spine_lean_rad)
            lean, tilt = posed.spine_lean_rad, posed.head_tilt_rad
            neutral = replace(neutral, spine_lean_rad=lean, head_tilt_rad=tilt, limbs=limbs)
    except (GestureRobotError, ValueError, OSError) as exc:
        print(f"skeleton_neutral: {exc}", file=sys.stderr)
        return 2
    print(f"# mapping '{mapping.name}', {positions.shape[0]} frames")
    print(neutral.toml_table(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())

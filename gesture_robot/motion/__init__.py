"""Motion data: BVH reading and forward kinematics, resampling to 20 fps, the paper's motion
features, datasets of paired audio + BVH, and the synthetic corpus.

Modules: `bvh` (parse_bvh, BvhFile), `bvh_write` (write_bvh), `rotations` (Euler matrices),
`resample` (resample_positions), `features` (motion_features, motion_velocities), `dataset`
(discover_pairs, load_take, load_takes, split_pairs), `trinity_skeleton` (the 46-joint skeleton of
the published model), `speech_events` (pauses and stressed syllables in audio), `synth_voice`,
`synth_gestures`, `synth_corpus` (what `gesture-robot synth-corpus` writes).
"""

from gesture_robot.motion.bvh import BvhError, BvhFile, BvhJoint, parse_bvh
from gesture_robot.motion.dataset import (DatasetError, LengthMismatchError, Pair, Split, Take, discover_pairs,
                                          load_take, load_takes, split_pairs)
from gesture_robot.motion.features import motion_features
from gesture_robot.motion.resample import resample_positions

__all__ = ["BvhError", "BvhFile", "BvhJoint", "parse_bvh", "DatasetError", "LengthMismatchError", "Pair", "Split",
           "Take", "discover_pairs", "load_take", "load_takes", "split_pairs", "motion_features",
           "resample_positions"]

"""Generic retargeting (direction matching on the robot's own model) against NAO's analytic IK.

On the NAO-like robot the damped least-squares solve on `sim/nao_like.xml` must give the angles
of the analytic IK (`retarget/ik.py`, which inverts `nao_kinematics` exactly) wherever both are
defined: a straight elbow leaves its yaw, and a straight-on hand its wrist, undefined. A torso the
robot has (Poppy's) follows the speaker's spine on the same solve.
"""

from __future__ import annotations

import numpy as np
import pytest

from gesture_robot.description import NAO_JOINTS, load_robot
from gesture_robot.retarget import (
    MAPPINGS,
    NAO_ANGLE_NAMES,
    TRINITY46_JOINT_NAMES,
    NaoIK,
    Retargeter,
    nao_skeleton_positions,
)
from gesture_robot.retarget.nao_kinematics import ANGLE_INDEX

#: Skeletons drawn from NAO angles (`nao_skeleton_positions`) stand straight with the head level, so
#: they are read as they are: without the Trinity data's neutral lean and head tilt (`retarget/neutral.py`).
DRAWN_MAPPING = MAPPINGS["trinity46"].with_neutral(None)

#: The issue's bound on the two solvers' difference (rad).
AGREEMENT_RAD = 0.01
FPS = 20.0


def gesturing_angles(seconds: float, seed: int) -> np.ndarray:
    """(T, 14) NAO angles swinging smoothly over ~70 % of every joint's range (as gestures move)."""
    rng = np.random.default_rng(seed)
    low = np.array([NAO_JOINTS[n].min_rad for n in NAO_ANGLE_NAMES])
    high = np.array([NAO_JOINTS[n].max_rad for n in NAO_ANGLE_NAMES])
    t = np.arange(int(seconds * FPS))[:, None] / FPS
    angles = 0.5 * (low + high) + 0.35 * (high - low) * np.sin(
        2 * np.pi * rng.uniform(0.2, 0.8, 14) * t + rng.uniform(0, 2 * np.pi, 14)
    )
    angles[:, ANGLE_INDEX["HeadYaw"]] = 0.5 * np.sin(t[:, 0])
    angles[:, ANGLE_INDEX["HeadPitch"]] = 0.3 * np.sin(0.7 * t[:, 0])
    return angles


@pytest.fixture(scope="module")
def nao():
    return load_robot("nao_sim")


def test_the_generic_solve_agrees_with_the_analytic_ik_on_the_nao_like_robot(nao) -> None:
    mapping = DRAWN_MAPPING
    angles = gesturing_angles(20.0, seed=3)
    poses = np.array([nao_skeleton_positions(a, TRINITY46_JOINT_NAMES, mapping, nao.kinematics) for a in angles])
    analytic = NaoIK(mapping.indices(TRINITY46_JOINT_NAMES), np.zeros(14))
    expected = np.array([analytic.solve(p) for p in poses])[:, [ANGLE_INDEX[n] for n in nao.joint_names]]
    _, generic = Retargeter(nao, mapping).sequence(poses)
    difference = np.abs(np.angle(np.exp(1j * (generic - expected))))
    # Defined: the elbow bent (its yaw) and the hand not edge-on along the forearm (its wrist).
    defined = np.ones_like(difference, dtype=bool)
    for side in "LR":
        bent = np.abs(angles[:, ANGLE_INDEX[side + "ElbowRoll"]]) > 0.1
        defined[:, nao.index(side + "ElbowYaw")] = bent
        defined[:, nao.index(side + "WristYaw")] = bent
    assert difference[defined].max() <= AGREEMENT_RAD, float(difference[defined].max())
    assert np.abs(expected - angles[:, [ANGLE_INDEX[n] for n in nao.joint_names]])[defined].max() < 1e-6


def test_the_same_frames_give_the_same_angles(nao) -> None:
    mapping = DRAWN_MAPPING
    poses = np.array(
        [
            nao_skeleton_positions(a, TRINITY46_JOINT_NAMES, mapping, nao.kinematics)
            for a in gesturing_angles(3.0, seed=5)
        ]
    )
    first, _ = Retargeter(nao, mapping).sequence(poses)
    second, _ = Retargeter(nao, mapping).sequence(poses)
    assert np.array_equal(first, second)
    assert np.all(first >= nao.pos_min) and np.all(first <= nao.pos_max)


def test_a_non_finite_frame_holds_the_previous_angles(nao) -> None:
    mapping = DRAWN_MAPPING
    poses = np.array(
        [
            nao_skeleton_positions(a, TRINITY46_JOINT_NAMES, mapping, nao.kinematics)
            for a in gesturing_angles(1.0, seed=7)
        ]
    )
    poses[10, 5] = np.nan
    retargeter = Retargeter(nao, mapping)
    angles, _ = retargeter.sequence(poses)
    assert np.array_equal(angles[10], angles[9]) and retargeter.non_finite_frames == 1


def _leaning_speaker(forward_rad: np.ndarray, left_rad: np.ndarray) -> np.ndarray:
    """(T, 46, 3) a Trinity skeleton (cm; x left, y up, z forward), arms hanging, whose body above the hips
    leans forward and to its left by these angles (a turn about the left axis, then about forward)."""
    row = {n: i for i, n in enumerate(TRINITY46_JOINT_NAMES)}
    upright = np.zeros((len(TRINITY46_JOINT_NAMES), 3))
    for name, point in (("Spine3", (0, 45, 0)), ("Neck", (0, 55, 0)), ("Neck1", (0, 58, 0)), ("Head", (0, 65, 0))):
        upright[row[name]] = point
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        upright[row[f"{side}Shoulder"]] = (sign * 8.0, 48.0, 0.0)
        upright[row[f"{side}Arm"]] = (sign * 18.0, 48.0, 0.0)
        upright[row[f"{side}ForeArm"]] = (sign * 18.0, 18.0, 2.0)
        for name in TRINITY46_JOINT_NAMES:
            if name.startswith(f"{side}Hand"):
                upright[row[name]] = (sign * 18.0, -9.0, 4.0)
    poses = []
    for a, b in zip(forward_rad, left_rad):
        # About +x (left) by a: up tilts towards +z (forward); about +z (forward) by -b: up tilts towards +x (left).
        about_left = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
        about_forward = np.array([[np.cos(-b), -np.sin(-b), 0], [np.sin(-b), np.cos(-b), 0], [0, 0, 1]])
        poses.append(upright @ (about_forward @ about_left).T)
    return np.array(poses)


def _torso_up(robot, angles: np.ndarray) -> np.ndarray:
    """(T, 3) the robot's torso top's up axis in the frame of the body the torso chain hangs from."""
    import mujoco

    from gesture_robot.sim.body_model import compile_body_model

    model = compile_body_model(robot)
    data = mujoco.MjData(model)
    joint = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in robot.joint_names}
    chain = robot.chains["torso"]
    top, base = model.jnt_bodyid[joint[chain[-1]]], model.body_parentid[model.jnt_bodyid[joint[chain[0]]]]
    out = []
    for frame in angles:
        for name, value in zip(robot.joint_names, frame):
            data.qpos[model.jnt_qposadr[joint[name]]] = value
        mujoco.mj_kinematics(model, data)
        out.append(data.xmat[base].reshape(3, 3).T @ data.xmat[top].reshape(3, 3)[:, 2])
    return np.array(out)


def test_poppys_torso_follows_the_speakers_spine_within_its_range() -> None:
    """Issue 20: a torso the robot has follows the human's spine. Leans inside Poppy's bust range (forward and
    back 0.2 rad, sideways 0.3 rad) are shown as they are (the chest's up axis within 0.01 rad of the
    speaker's spine; measured 3e-6); a lean back past it (0.7 rad, the bust_y stop is 0.40 rad back) leans
    the robot back as far as its range allows, never past it."""
    robot = load_robot("poppy_torso")
    t = np.arange(120) / FPS
    forward, left = 0.2 * np.sin(2 * np.pi * 0.3 * t), 0.3 * np.sin(2 * np.pi * 0.2 * t + 1.0)
    retargeter = Retargeter(robot, DRAWN_MAPPING)
    angles, _ = retargeter.sequence(_leaning_speaker(forward, left))
    shown = _torso_up(robot, angles)
    # The speaker's spine in the robot's frame (x forward, y left, z up): the two turns applied to up.
    wanted = np.stack([np.sin(forward), np.cos(forward) * np.sin(left), np.cos(forward) * np.cos(left)], axis=1)
    apart = np.arccos(np.clip((shown * wanted).sum(axis=1), -1.0, 1.0))
    assert apart.max() < 0.01, float(apart.max())
    back = np.full(40, -0.7)
    leaned_back, _ = Retargeter(robot, DRAWN_MAPPING).sequence(_leaning_speaker(back, np.zeros(40)))
    bust_y = robot.index("bust_y")
    assert np.all(leaned_back >= robot.pos_min) and np.all(leaned_back <= robot.pos_max)
    assert leaned_back[-1, bust_y] > robot.pos_max[bust_y] - 0.02  # back as far as it goes
    assert _torso_up(robot, leaned_back[-1:])[0, 0] < -0.3  # the chest leans back

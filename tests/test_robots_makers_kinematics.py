"""Our OP3 and Poppy Torso bodies turn their arms as the makers' own descriptions do.

OP3: ROBOTIS's URDF joints are written here as the data they are (origin xyz, rpy, axis;
ROBOTIS-GIT/ROBOTIS-OP3-Common robotis_op3_description/_urdf/robotis_op3.structure.{l,r}arm.xacro)
and moved by forward kinematics here; our MJCF (sim/op3.xml) is moved by MuJoCo at the same angles
over the joints' whole ranges: every arm link must sit and turn exactly as the URDF's. A flipped
axis or sign, a swapped joint or a wrong zero shows as a link elsewhere.

Poppy Torso: its URDF (poppy-project/poppy-torso hardware/URDF/robots/Poppy_Torso.URDF) counts its
angles from other zeros than pypot's configuration (software/poppy_torso/configuration/
poppy_torso.json), whose angles the servos and our robot file use, so the signs are checked
against the configuration itself: its lopsided ranges say which way each arm joint's long side
goes. l/r_arm_z (symmetric +-90 deg) is not pinned by that.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gesture_robot.description import load_robot

# (joint, parent joint or None, origin xyz, origin rpy, axis)
OP3_ARMS = (
    ("l_sho_pitch", None, (-0.001, 0.06, 0.111), (0, 0, 0), (0, 1, 0)),
    ("l_sho_roll", "l_sho_pitch", (0.019, 0.0285, -0.010), (0, 0, 0), (-1, 0, 0)),
    ("l_el", "l_sho_roll", (0.0, 0.0904, -0.0001), (0, 0, 0), (1, 0, 0)),
    ("r_sho_pitch", None, (-0.001, -0.06, 0.111), (0, 0, 0), (0, -1, 0)),
    ("r_sho_roll", "r_sho_pitch", (0.019, -0.0285, -0.010), (0, 0, 0), (-1, 0, 0)),
    ("r_el", "r_sho_roll", (0.0, -0.0904, -0.0001), (0, 0, 0), (1, 0, 0)),
)
#: OP3's MJCF bodies are the URDF's links: the link each joint moves.
OP3_LINKS = {"l_sho_pitch": "l_sho_pitch_link", "l_sho_roll": "l_sho_roll_link", "l_el": "l_el_link"}
OP3_LINKS |= {"r_sho_pitch": "r_sho_pitch_link", "r_sho_roll": "r_sho_roll_link", "r_el": "r_el_link"}

#: poppy_torso.json angle_limit (deg, pypot's angles, which the robot file's servos use): each arm joint's
#: range is lopsided, its long side the human one (a shoulder raises the arm forward further than back,
#: swings it out further than in; an elbow bends one way).
POPPY_LIMITS_DEG = {
    "l_shoulder_y": (-120, 155),
    "r_shoulder_y": (-155, 120),
    "l_shoulder_x": (-105, 110),
    "r_shoulder_x": (-110, 105),
    "l_elbow_y": (-140, 0),
    "r_elbow_y": (0, 147),
}


def _rotation(axis: tuple[float, ...], angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    skew = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * skew + (1 - math.cos(angle)) * skew @ skew


def _rpy(rpy: tuple[float, ...]) -> np.ndarray:
    roll, pitch, yaw = rpy
    return _rotation((0, 0, 1), yaw) @ _rotation((0, 1, 0), pitch) @ _rotation((1, 0, 0), roll)


def urdf_frames(joints, angles: dict[str, float]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(position, rotation) in the URDF's base frame of the link each joint moves, at `angles`."""
    frames: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, parent, xyz, rpy, axis in joints:
        p, r = frames[parent] if parent else (np.zeros(3), np.eye(3))
        frames[name] = (p + r @ np.array(xyz, dtype=np.float64), r @ _rpy(rpy) @ _rotation(axis, angles.get(name, 0.0)))
    return frames


def _our_world(robot_name: str, angles: dict[str, float]):
    import mujoco

    from gesture_robot.sim.body_model import compile_body_model

    robot = load_robot(robot_name)
    model = compile_body_model(robot)
    data = mujoco.MjData(model)
    for name, value in angles.items():
        data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]] = value
    mujoco.mj_kinematics(model, data)
    return model, data, robot


def _random_arm_angles(robot_name: str, names: list[str], seed: int) -> dict[str, float]:
    robot = load_robot(robot_name)
    rng = np.random.default_rng(seed)
    return {n: float(rng.uniform(robot.joint(n).min_rad, robot.joint(n).max_rad)) for n in names}


@pytest.mark.parametrize("seed", range(12))
def test_op3_arm_links_sit_and_turn_as_robotis_urdf_says(seed: int) -> None:
    import mujoco

    angles = _random_arm_angles("op3", [j[0] for j in OP3_ARMS], seed)
    model, data, _ = _our_world("op3", angles)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "body_link")
    base_p, base_r = data.xpos[base], data.xmat[base].reshape(3, 3)
    for joint, (p, r) in urdf_frames(OP3_ARMS, angles).items():
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OP3_LINKS[joint])
        ours_p = base_r.T @ (data.xpos[body] - base_p)
        ours_r = base_r.T @ data.xmat[body].reshape(3, 3)
        assert np.allclose(ours_p, p, atol=1e-6), joint
        assert np.allclose(ours_r, r, atol=1e-6), joint


def _long_side_rad(name: str) -> float:
    low, high = POPPY_LIMITS_DEG[name]
    return math.radians(0.5 * (high if abs(high) > abs(low) else low))


@pytest.mark.parametrize("side", ["l", "r"])
def test_poppys_arm_joints_turn_the_way_the_poppy_project_configuration_ranges_say(side: str) -> None:
    """Halfway along each joint's long side: the shoulder's pitch raises the arm forward, its roll swings it
    out from the body, the elbow bends the forearm forward (arms hanging at pypot's 0, the rest pose)."""
    import mujoco

    chain = "left_arm" if side == "l" else "right_arm"
    outward = 1.0 if side == "l" else -1.0
    checks = ((f"{side}_shoulder_y", "shoulder", "elbow", 0), (f"{side}_shoulder_x", "shoulder", "elbow", 1))
    checks += ((f"{side}_elbow_y", "elbow", "wrist", 0),)
    for joint, start, end, axis in checks:
        model, data, _ = _our_world("poppy_torso", {joint: _long_side_rad(joint)})

        def site(point: str) -> np.ndarray:
            return data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{chain}_{point}")]

        segment = site(end) - site(start)
        toward = segment[axis] / np.linalg.norm(segment) * (outward if axis == 1 else 1.0)
        assert toward > 0.5, (joint, segment)


def test_op3s_rest_pose_hangs_the_hands_below_the_shoulders() -> None:
    """OP3's rest (op3_base_module ini_pose: roll 45 deg, elbow 45 deg) on ROBOTIS's own kinematics."""
    op3 = load_robot("op3")
    urdf = urdf_frames(OP3_ARMS, {n: float(op3.rest_pose[op3.index(n)]) for n in OP3_LINKS})
    for side in ("l", "r"):
        assert urdf[f"{side}_el"][0][2] < urdf[f"{side}_sho_roll"][0][2] - 0.05, side


@pytest.mark.parametrize("side", ["l", "r"])
def test_op3s_forearm_line_bends_from_the_upper_arm_by_the_elbow_angle(side: str) -> None:
    """The line retargeting reads as OP3's forearm (sites `<arm>_forearm` -> `<arm>_wrist`) runs along the
    upper arm at a straight elbow and bends from it by the elbow's angle: both links' centres of mass lie on
    one line along the arm (Menagerie op3.xml inertials). A line skewed off the arm (it was 15 deg, through
    twice the forearm's centre-of-mass offset) turns every forearm the solver shows out of the arm's plane."""
    import mujoco

    chain = "left_arm" if side == "l" else "right_arm"
    for elbow_rad in (-1.5, -0.6, 0.0, 0.7, 1.5):
        angles = _random_arm_angles("op3", [f"{side}_sho_pitch", f"{side}_sho_roll"], seed=int(10 * elbow_rad) + 20)
        model, data, _ = _our_world("op3", angles | {f"{side}_el": elbow_rad})

        def site(point: str) -> np.ndarray:
            return data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{chain}_{point}")]

        upper, fore = site("elbow") - site("shoulder"), site("wrist") - site("forearm")
        bend = math.acos(float(upper @ fore) / float(np.linalg.norm(upper) * np.linalg.norm(fore)))
        assert abs(bend - abs(elbow_rad)) < math.radians(1.0), (elbow_rad, math.degrees(bend))

"""GestureController: homing, 20 fps interpolation, speech blending, amplitude, determinism.

All on virtual clocks: the test owns time and calls `step(now)` once per control period.
"""

from __future__ import annotations

import numpy as np
import pytest

from gesture_robot.control import GestureController
from gesture_robot.control.controller import smoothstep
from gesture_robot.description import load_robot
from gesture_robot.errors import SafetyError

RATE_HZ = 100.0
DT = 1.0 / RATE_HZ
FRAME_FPS = 20.0


@pytest.fixture(scope="module")
def robot():
    return load_robot("nao_sim")


def finite_differences(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity, acceleration, jerk of commands (T, n); row 0 is a pose the robot rested at."""
    padded = np.vstack([positions[:1]] * 3 + [positions[1:]])
    velocity = np.diff(padded, axis=0) / DT
    acceleration = np.diff(velocity, axis=0) / DT
    return velocity, acceleration, np.diff(acceleration, axis=0) / DT


def assert_within_limits(robot, positions: np.ndarray) -> None:
    velocity, acceleration, jerk = finite_differences(positions)
    tol = 1e-6
    assert (positions >= robot.pos_min - tol).all() and (positions <= robot.pos_max + tol).all()
    assert (np.abs(velocity) <= robot.vel_max + tol).all()
    assert (np.abs(acceleration) <= robot.acc_max + tol).all()
    assert (np.abs(jerk) <= robot.jerk_max + tol).all()


def run(controller: GestureController, start_s: float, seconds: float) -> tuple[np.ndarray, float]:
    steps = int(round(seconds * RATE_HZ))
    out = [controller.step(start_s + k * DT) for k in range(steps)]
    return np.array(out), start_s + steps * DT


def homed_controller(robot, **kwargs) -> tuple[GestureController, float]:
    controller = GestureController(robot, DT, frame_fps=FRAME_FPS, present_positions=robot.rest_pose, **kwargs)
    _, now = run(controller, 0.0, 0.1)
    assert controller.homed
    return controller, now


def gesture_pose(robot) -> np.ndarray:
    """A pose well away from rest, inside every limit."""
    return (
        robot.rest_pose
        + 0.4 * (0.5 * (robot.pos_min + robot.pos_max) - robot.rest_pose)
        + 0.1 * np.sign(0.5 * (robot.pos_min + robot.pos_max) - robot.rest_pose)
    )


def test_start_moves_from_the_present_pose_to_rest_within_limits(robot) -> None:
    present = robot.pos_min + 0.1 * (robot.pos_max - robot.pos_min)  # far from rest on every joint
    controller = GestureController(robot, DT, frame_fps=FRAME_FPS, present_positions=present)
    controller.set_speaking(True)
    controller.push_frames(np.tile(robot.pos_max, (60, 1)), 0.0)  # must be ignored while homing
    positions, _ = run(controller, 0.0, 3.0)
    assert np.abs(positions[0] - present).max() < 0.01, "first command jumps away from the present pose"
    assert controller.homed
    reached = np.flatnonzero((np.abs(positions - robot.rest_pose) < 1e-3).all(axis=1))[0]
    assert np.abs(positions[reached] - robot.rest_pose).max() < 1e-3
    assert (positions[:reached] <= robot.pos_max - 0.05).all(), "gesture frames acted during homing"
    assert_within_limits(robot, np.vstack([present, positions]))


def test_interpolation_between_frames_is_linear_and_never_overshoots(robot) -> None:
    controller, now = homed_controller(robot)
    controller.set_speaking(True)
    low = robot.pos_max - 0.3
    frames = np.array([low, robot.pos_max] * 20)  # 20 fps square wave touching the upper limit
    controller.push_frames(frames, now)
    targets, positions = [], []
    for k in range(int(2.0 * RATE_HZ)):
        positions.append(controller.step(now + k * DT))
        targets.append(controller.last_target.copy())
    targets, positions = np.array(targets), np.array(positions)
    assert (targets <= robot.pos_max + 1e-12).all()
    assert (positions <= robot.pos_max + 1e-6).all(), "the commanded motion overshot the joint limit"
    # Once fully blended in, the target halfway between two frames is their mean.
    controller2, now2 = homed_controller(robot, blend_seconds=0.01)
    controller2.set_speaking(True)
    controller2.push_frames(np.array([robot.rest_pose, gesture_pose(robot)] * 4), now2)
    run(controller2, now2, 0.1)
    controller2.step(now2 + 0.125)  # halfway between frames 2 (0.1 s) and 3 (0.15 s)
    expected = 0.5 * (robot.rest_pose + gesture_pose(robot))
    assert np.abs(controller2.last_target - expected).max() < 1e-9


def test_blends_to_rest_when_speech_stops_and_back_when_it_resumes(robot) -> None:
    controller, now = homed_controller(robot, blend_seconds=0.5)
    pose = gesture_pose(robot)
    controller.push_frames(np.tile(pose, (200, 1)), now)  # 10 s of a held gesture
    controller.set_speaking(True)
    positions, now = run(controller, now, 2.0)
    assert np.abs(positions[-1] - pose).max() < 1e-3, "did not blend into the gesture while speaking"
    controller.set_speaking(False)
    after_stop, now = run(controller, now, 0.25)
    assert 0.05 < controller.weight < 0.95, "blend to rest is not gradual"
    after_stop2, now = run(controller, now, 1.75)
    assert np.abs(after_stop2[-1] - robot.rest_pose).max() < 1e-3, "did not return to rest in silence"
    controller.set_speaking(True)
    resumed, now = run(controller, now, 2.0)
    assert np.abs(resumed[-1] - pose).max() < 1e-3, "did not blend back when speech resumed"
    assert_within_limits(robot, np.vstack([robot.rest_pose, positions, after_stop, after_stop2, resumed]))


def test_blends_to_rest_when_frames_run_out_while_speaking(robot) -> None:
    controller, now = homed_controller(robot, blend_seconds=0.3)
    controller.set_speaking(True)
    controller.push_frames(np.tile(gesture_pose(robot), (20, 1)), now)  # 1 s of frames only
    positions, _ = run(controller, now, 3.0)
    assert np.abs(positions[-1] - robot.rest_pose).max() < 1e-3


@pytest.mark.parametrize("amplitude", [0.0, 0.5, 1.0, 1.5])
def test_amplitude_scales_gestures_around_rest_and_stays_inside_limits(robot, amplitude: float) -> None:
    controller, now = homed_controller(robot, amplitude=amplitude, blend_seconds=0.1)
    pose = gesture_pose(robot)
    controller.set_speaking(True)
    controller.push_frames(np.tile(pose, (80, 1)), now)
    positions, _ = run(controller, now, 3.0)
    expected = np.clip(robot.rest_pose + amplitude * (pose - robot.rest_pose), robot.pos_min, robot.pos_max)
    assert np.abs(positions[-1] - expected).max() < 1e-3
    assert_within_limits(robot, np.vstack([robot.rest_pose, positions]))


def test_amplitude_outside_0_to_1_5_is_refused(robot) -> None:
    controller = GestureController(robot, DT, frame_fps=FRAME_FPS)
    for bad in (-0.1, 1.6, float("nan")):
        with pytest.raises(SafetyError, match="amplitude"):
            controller.set_amplitude(bad)


def test_same_inputs_give_bitwise_identical_commands(robot) -> None:
    rng = np.random.default_rng(7)
    frames = rng.uniform(robot.pos_min, robot.pos_max, size=(40, robot.pos_min.size))

    def session() -> np.ndarray:
        controller = GestureController(robot, DT, frame_fps=FRAME_FPS, present_positions=robot.rest_pose + 0.05)
        controller.set_speaking(True)
        controller.push_frames(frames, 0.5)
        return run(controller, 0.0, 2.5)[0]

    assert np.array_equal(session(), session())


def test_non_finite_frame_values_hold_the_last_good_target(robot) -> None:
    controller, now = homed_controller(robot, blend_seconds=0.05)
    pose = gesture_pose(robot)
    frames = np.tile(pose, (60, 1))
    frames[30:, 3] = np.nan
    controller.set_speaking(True)
    controller.push_frames(frames, now)
    positions, _ = run(controller, now, 2.5)
    assert np.isfinite(positions).all()
    assert abs(positions[-1, 3] - pose[3]) < 1e-3
    assert controller.dropped_frame_values == 30
    controller.set_speaking(False)
    resting, _ = run(controller, now + 2.5, 2.0)
    assert np.abs(resting[-1] - robot.rest_pose).max() < 1e-3, "a joint with missing values must still rest"


def test_smoothstep_is_flat_at_both_ends() -> None:
    assert smoothstep(0.0) == 0.0 and smoothstep(1.0) == 1.0 and smoothstep(0.5) == 0.5
    assert smoothstep(0.01) < 0.001 and smoothstep(0.99) > 0.999


def test_breathe_idle_sways_slowly_around_rest_in_silence_and_rest_idle_holds_still(robot) -> None:
    from gesture_robot.control.controller import BREATHE_HZ

    breathing = GestureController(robot, DT, frame_fps=FRAME_FPS, present_positions=robot.rest_pose, idle="breathe")
    positions, _ = run(breathing, 0.0, 2.0 / BREATHE_HZ)  # two breaths, from rest
    pitch = robot.index("LShoulderPitch")
    sway = positions[:, pitch] - robot.rest_pose[pitch]
    assert np.ptp(sway) == pytest.approx(2 * abs(robot.breathe_peak_rad[pitch]), rel=0.05)  # the robot file's [idle]
    assert robot.breathe_peak_rad[pitch] != 0.0
    assert_within_limits(robot, np.vstack([robot.rest_pose, positions]))
    still, now = homed_controller(robot, idle="rest")
    positions, _ = run(still, now, 2.0)
    assert np.abs(positions - robot.rest_pose).max() == 0.0
    with pytest.raises(SafetyError, match="idle mode"):
        GestureController(robot, DT, frame_fps=FRAME_FPS, idle="dance")


@pytest.mark.parametrize("name", ["op3", "poppy_torso"])
def test_every_shipped_body_breathes_with_its_own_idle_joints(name: str) -> None:
    """The idle is the robot file's `[idle]`, not NAO's joints: each body sways exactly the joints it names,
    by their peaks, around its rest pose, inside every limit; every other joint holds its rest."""
    from gesture_robot.control.controller import BREATHE_HZ

    body = load_robot(name)
    breathing = GestureController(body, DT, frame_fps=FRAME_FPS, present_positions=body.rest_pose, idle="breathe")
    positions, _ = run(breathing, 0.0, 2.0 / BREATHE_HZ)
    sway = np.ptp(positions - body.rest_pose, axis=0)
    assert np.count_nonzero(body.breathe_peak_rad) >= 3
    assert sway == pytest.approx(2 * np.abs(body.breathe_peak_rad), rel=0.05, abs=1e-12)
    assert_within_limits(body, np.vstack([body.rest_pose, positions]))

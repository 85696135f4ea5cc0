"""Rendering: real non-blank frames, a valid MP4 with an audio stream, the control-rate plan."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
import soundfile

from gesture_robot.cli import main
from gesture_robot.description import load_robot
from gesture_robot.sim.world import SimWorld
from gesture_robot.video.captions import Captions
from gesture_robot.video.render import RenderOptions, render_video
from gesture_robot.video.skeleton import (
    SKELETON_HEIGHT_M,
    SkeletonDrawer,
    interpolate_frames,
    skeleton_bones,
    skeleton_to_world,
    widen_camera_for_skeleton,
)

CLIP_SECONDS = 1.5


@pytest.fixture(scope="module")
def world() -> SimWorld:
    with SimWorld(load_robot("nao_sim")) as made:
        yield made


def test_frames_are_real_images_of_the_robot(world: SimWorld) -> None:
    world.reset()
    rest = world.render("front").astype(np.int16)
    assert rest.shape == (480, 640, 3)
    assert rest.std() > 20  # sky, floor and a white/orange robot, not one flat colour
    raised = world.robot.rest_pose.copy()
    raised[world.robot.index("LShoulderPitch")] = -1.2  # left arm up
    world.reset(raised)
    moved = world.render("front").astype(np.int16)
    changed = np.abs(moved - rest).max(axis=2) > 40
    # The left arm is on the image's right in the front view (the robot faces the camera).
    columns = np.flatnonzero(changed.any(axis=0))
    assert changed.sum() > 1500 and columns.mean() > 320


def test_both_cameras_see_the_robot(world: SimWorld) -> None:
    world.reset()
    front, three_quarter = world.render("front"), world.render("three_quarter")
    assert np.abs(front.astype(int) - three_quarter.astype(int)).mean() > 10
    for frame in (front, three_quarter):
        orange = (frame[..., 0] > 200) & (frame[..., 1] > 90) & (frame[..., 1] < 170) & (frame[..., 2] < 80)
        assert orange.sum() > 500  # the robot's orange shoulders, ears and feet are in view


def test_interpolation_is_linear_between_model_frames_and_held_past_the_ends() -> None:
    values = np.array([[0.0], [1.0], [3.0]])
    out = interpolate_frames(values, fps=20.0, times_s=np.array([0.0, 0.025, 0.075, 0.5]))
    assert out[:, 0] == pytest.approx([0.0, 0.5, 2.0, 3.0])


def test_skeleton_faces_the_camera_upright_beside_the_robot() -> None:
    # Trinity frame: +Y up, facing -Z, the speaker's right arm at +X (cm).
    pose = np.array([[0, 0, 0], [0, 60, 0], [30, 50, 0], [-30, 50, 0], [0, 50, -20]], dtype=float)
    world = skeleton_to_world(pose[None], up_axis="+y", facing="-z")[0]
    hips, head, right, left, nose = world
    assert head[2] > hips[2] + 0.2  # up is up
    assert right[1] < left[1]  # the right hand is on the robot's right (-Y)
    assert nose[0] > head[0]  # facing +X, towards the front camera
    assert (head[2] - hips[2]) == pytest.approx(SKELETON_HEIGHT_M, abs=1e-6)


def test_bones_of_unnamed_joints_hang_from_the_nearest_earlier_joint() -> None:
    pose = np.array([[0, 0, 0], [0, 0, 1], [0, 1, 1], [0, 2, 1], [0, -1, 1]], dtype=float)
    assert skeleton_bones(pose) == [(0, 1), (1, 2), (2, 3), (1, 4)]


def test_an_elbow_hangs_from_its_shoulder_even_when_the_spine_is_nearer() -> None:
    # An arm hanging down: the elbow (ForeArm) is 6 cm from Spine1 but 30 cm from its shoulder.
    names = (
        "Hips",
        "Spine",
        "Spine1",
        "RightShoulder",
        "RightArm",
        "RightForeArm",
        "RightHand",
        "RightHandIndex1",
        "RightHandIndex2",
        "Neck",
        "Head",
    )
    pose = np.array(
        [
            [0, 0, 0],
            [0, 12, 0],
            [0, 22, 0],
            [3, 45, 0],
            [17, 48, 0],
            [6, 20, 0],
            [8, 0, 0],
            [8, -9, 0],
            [8, -13, 0],
            [0, 50, 0],
            [0, 62, 0],
        ],
        dtype=float,
    )
    parents = {names[child]: names[parent] for parent, child in skeleton_bones(pose, names)}
    assert parents == {
        "Spine": "Hips",
        "Spine1": "Spine",
        "RightShoulder": "Spine1",
        "RightArm": "RightShoulder",
        "RightForeArm": "RightArm",
        "RightHand": "RightForeArm",
        "RightHandIndex1": "RightHand",
        "RightHandIndex2": "RightHandIndex1",
        "Neck": "Spine1",
        "Head": "Neck",
    }


def _pixel(world: SimWorld, camera: str, point: np.ndarray, width: int = 640, height: int = 480) -> tuple[int, int]:
    """(row, column) where a world point (m) lands in a frame of the named camera (pinhole model)."""
    camera_id = world.camera_id(camera)
    rotation = world.data.cam_xmat[camera_id].reshape(3, 3)  # columns: camera right, up, backwards
    local = rotation.T @ (point - world.data.cam_xpos[camera_id])
    focal = (height / 2) / np.tan(np.radians(world.model.cam_fovy[camera_id]) / 2)
    return int(round(height / 2 - focal * local[1] / -local[2])), int(round(width / 2 + focal * local[0] / -local[2]))


def _skeleton_pixels(frame: np.ndarray, without_skeleton: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels the skeleton's blue bones and joints changed (the robot's eyes are cyan)."""
    red, blue = frame[..., 0].astype(int), frame[..., 2].astype(int)
    changed = np.abs(frame.astype(int) - without_skeleton.astype(int)).max(axis=2) > 30
    return changed & (blue > red + 60)


def test_front_view_draws_the_models_skeleton_upright_left_of_the_robot() -> None:
    from gesture_robot.model import load_model

    model = load_model()
    positions = model.generate(np.zeros(16000, np.float32), 16000)  # silence: the model's rest pose
    skeleton = skeleton_to_world(positions, model.skeleton.up_axis, model.skeleton.facing)
    drawer = SkeletonDrawer(skeleton, model.fps, model.joint_names).at(0.5)
    with SimWorld(load_robot("nao_sim")) as world:
        widen_camera_for_skeleton(world, "front")
        world.reset()
        frame, robot_only = world.render("front", decorate=drawer), world.render("front")
        pose = drawer._pose
        head_row, head_column = _pixel(world, "front", drawer.head_ball()[0])
        hips_row, hips_column = _pixel(world, "front", pose[0])
        right_hand, left_hand = (
            _pixel(world, "front", pose[model.joint_names.index(name)]) for name in ("RightHand", "LeftHand")
        )
        robot_column = _pixel(world, "front", world.data.body("torso").xpos)[1]
    blue = _skeleton_pixels(frame, robot_only)
    assert blue[head_row - 3 : head_row + 4, head_column - 3 : head_column + 4].all()  # the head is drawn
    assert blue[hips_row - 2 : hips_row + 3, hips_column - 2 : hips_column + 3].any()  # and the hips
    assert head_row < hips_row - 60  # head on top, upright
    assert abs(head_column - hips_column) < 15
    rows, columns = np.nonzero(blue)
    assert rows.min() >= head_row - 20  # nothing above the head
    assert columns.max() < robot_column - 60  # beside the robot, on its right
    # Facing the camera like the robot: the speaker's right hand on the image's left, both below the head.
    assert right_hand[1] < hips_column < left_hand[1]
    assert right_hand[0] > head_row + 60 and left_hand[0] > head_row + 60


@pytest.fixture(scope="module")
def speech_clip(iva19_dir: Path, tmp_path_factory) -> Path:
    samples, rate = soundfile.read(iva19_dir / "golden" / "synthetic_voice_44k.wav", dtype="int16")
    path = tmp_path_factory.mktemp("audio") / "clip.wav"
    soundfile.write(path, samples[: int(CLIP_SECONDS * rate)], rate)
    return path


def _streams(path: Path) -> str:
    done = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)], capture_output=True, text=True, check=False
    )
    return done.stderr


@pytest.mark.slow
def test_render_command_writes_an_mp4_with_video_and_audio(
    iva19_model_path: Path, speech_clip: Path, tmp_path: Path
) -> None:
    out, still = tmp_path / "robot.mp4", tmp_path / "still.png"
    code = main(
        [
            "-q",
            "render",
            str(speech_clip),
            "-o",
            str(out),
            "--model",
            str(iva19_model_path),
            "--skeleton",
            "--still",
            str(still),
            "--still-at",
            "0.75",
        ]
    )
    assert code == 0
    info = _streams(out)
    assert re.search(r"Video: h264.*640x480.*25 fps", info), info
    assert re.search(r"Audio: aac.*44100 Hz", info), info
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == round(CLIP_SECONDS * 25) and seconds == pytest.approx(CLIP_SECONDS, abs=0.05)  # every frame
    decoded = [frame for frame in imageio_ffmpeg.read_frames(str(out))][1:]  # first item is metadata
    video = np.stack([np.frombuffer(f, np.uint8).reshape(480, 640, 3) for f in decoded]).astype(np.int16)
    assert video.std() > 20
    motion = np.abs(np.diff(video, axis=0)).mean(axis=(1, 2, 3))
    assert motion.max() > 0.3  # robot and skeleton move during speech
    import matplotlib.pyplot as plt

    picture = (plt.imread(still)[..., :3] * 255.0).astype(np.int16)
    nearest = int(np.argmin([np.abs(picture - frame).mean() for frame in video]))
    assert abs(nearest - round(0.75 * 25)) <= 1  # the still is the video's frame at 0.75 s


@pytest.mark.slow
def test_rendered_robot_gestures_in_speech_and_rests_in_the_pause(
    iva19_model_path: Path, iva19_dir: Path, tmp_path: Path
) -> None:
    from gesture_robot.model import GestureModel

    samples, rate = soundfile.read(iva19_dir / "golden" / "synthetic_voice_44k.wav", dtype="int16")
    speech_s, pause_s = 1.5, 2.0
    clip = np.r_[samples[: int(speech_s * rate)], np.zeros(int(pause_s * rate), np.int16)]
    audio = tmp_path / "speech_then_pause.wav"
    soundfile.write(audio, clip, rate)
    robot = load_robot("nao_sim")
    result = render_video(
        audio,
        tmp_path / "small.mp4",
        GestureModel.load(iva19_model_path),
        robot,
        RenderOptions(width=160, height=120, fps=20.0, progress=False),
    )
    period = result.control_period_s
    speaking = result.commanded[int(0.6 / period) : int(speech_s / period)]
    assert np.abs(speaking - robot.rest_pose).max() > 0.1  # arms gesture while speech is heard
    resting = result.present[-int(0.4 / period) :]
    assert np.abs(resting - robot.rest_pose).max() < 0.03  # and are back at rest in the pause
    assert result.speech[: int(speech_s / period)].mean() > 0.5 and not result.speech[-10:].any()


def test_render_refuses_a_wrong_output_name(tmp_path: Path, capsys) -> None:
    code = main(["render", str(tmp_path / "x.wav"), "-o", str(tmp_path / "video.avi")])
    assert code == 2
    assert "does not end in .mp4" in capsys.readouterr().err


def test_render_to_a_folder_is_a_clear_error(iva19_model_path: Path, speech_clip: Path, tmp_path: Path, capsys) -> None:
    folder = tmp_path / "video.mp4"
    folder.mkdir()
    code = main(["-q", "render", str(speech_clip), "-o", str(folder), "--model", str(iva19_model_path)])
    assert code == 2
    assert "is a folder" in capsys.readouterr().err


def test_a_still_past_the_end_of_the_speech_is_a_clear_error(tmp_path: Path, capsys) -> None:
    audio = tmp_path / "short.wav"
    soundfile.write(audio, np.zeros(8000, np.int16), 16000)  # 0.5 s
    code = main(
        [
            "-q",
            "render",
            str(audio),
            "-o",
            str(tmp_path / "r.mp4"),
            "--still",
            str(tmp_path / "s.png"),
            "--still-at",
            "3",
        ]
    )
    assert code == 2
    assert "outside short.wav (0 to 0.50 s)" in capsys.readouterr().err
    assert not (tmp_path / "r.mp4").exists()


def test_a_still_at_the_very_end_saves_the_last_frame(tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    from gesture_robot.bench.features import voice_like
    from gesture_robot.model import load_model

    audio = tmp_path / "short.wav"
    # 0.592 s of a voice-like signal: the captions say "speech" once the VAD hears it, so the
    # frames differ; the last 25 fps frame is at 0.56 s.
    soundfile.write(audio, voice_like(0.592, 16000), 16000)
    still, video = tmp_path / "s.png", tmp_path / "r.mp4"
    result = render_video(
        audio,
        video,
        load_model(),
        load_robot("nao_sim"),
        RenderOptions(width=160, height=120, progress=False),
        still_path=still,
        still_at_s=0.592,
    )
    picture = (plt.imread(still)[..., :3] * 255.0).astype(np.int16)
    decoded = [
        np.frombuffer(f, np.uint8).reshape(120, 160, 3).astype(np.int16)
        for f in list(imageio_ffmpeg.read_frames(str(video)))[1:]
    ]  # first item: metadata
    # 15 frames drawn (0 .. 0.56 s), and the file holds every one of them.
    assert result.frames == 15 and len(decoded) == 15
    distance = [float(np.abs(picture - frame).mean()) for frame in decoded]
    # Nearest to the video's last frame (H.264 is lossy, so not equal), clearly apart from the first.
    assert int(np.argmin(distance)) == len(decoded) - 1 and distance[-1] < 0.8 * distance[0]


def test_the_speech_caption_is_orange_while_speech_is_heard_and_grey_in_silence(world: SimWorld) -> None:
    world.reset()
    blank = np.full((480, 640, 3), 255, np.uint8)
    options = RenderOptions()
    captions = Captions(world, options.camera, options.width, options.height, skeleton_world=None)
    speaking, silent = captions(blank, True).astype(int), captions(blank, False).astype(int)
    corner = (slice(0, 40), slice(0, 320))

    def orange(frame: np.ndarray) -> int:
        return int(((frame[..., 0] - frame[..., 2] > 100) & (frame[..., 0] > 150))[corner].sum())

    assert orange(speaking) > 100 and orange(silent) == 0
    assert (np.abs(silent - 255).max(axis=2) > 60)[corner].sum() > 100  # the grey "no speech" caption
    assert (blank == 255).all()  # the renderer's frame is not changed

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
from gesture_robot.sim.render import (
    RenderOptions,
    interpolate_frames,
    render_video,
    skeleton_bones,
    skeleton_to_world,
    speech_per_cycle,
)
from gesture_robot.sim.world import SimWorld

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


def test_speech_state_is_held_over_the_control_cycles_of_each_model_frame() -> None:
    speech = np.array([True, False, True])
    per_cycle = speech_per_cycle(speech, fps=20.0, cycles=16, control_period_s=0.01)
    assert per_cycle.tolist() == [True] * 5 + [False] * 5 + [True] * 6


def test_skeleton_faces_the_camera_upright_beside_the_robot() -> None:
    # Trinity frame: +Y up, facing -Z, the speaker's right arm at +X (cm).
    pose = np.array([[0, 0, 0], [0, 60, 0], [30, 50, 0], [-30, 50, 0], [0, 50, -20]], dtype=float)
    world = skeleton_to_world(pose[None], up_axis="+y", facing="-z")[0]
    hips, head, right, left, nose = world
    assert head[2] > hips[2] + 0.2                 # up is up
    assert right[1] < left[1]                      # the right hand is on the robot's right (-Y)
    assert nose[0] > head[0]                       # facing +X, towards the front camera
    assert (head[2] - hips[2]) == pytest.approx(0.32, abs=1e-6)


def test_bones_hang_from_the_nearest_earlier_joint() -> None:
    pose = np.array([[0, 0, 0], [0, 0, 1], [0, 1, 1], [0, 2, 1], [0, -1, 1]], dtype=float)
    assert skeleton_bones(pose) == [(0, 1), (1, 2), (2, 3), (1, 4)]


@pytest.fixture(scope="module")
def model_path(iva19_dir: Path, tmp_path_factory) -> Path:
    from gesture_robot.model.iva19 import import_iva19

    return import_iva19(iva19_dir).save(tmp_path_factory.mktemp("model") / "iva19.pt")


@pytest.fixture(scope="module")
def speech_clip(iva19_dir: Path, tmp_path_factory) -> Path:
    samples, rate = soundfile.read(iva19_dir / "golden" / "synthetic_voice_44k.wav", dtype="int16")
    path = tmp_path_factory.mktemp("audio") / "clip.wav"
    soundfile.write(path, samples[: int(CLIP_SECONDS * rate)], rate)
    return path


def _streams(path: Path) -> str:
    done = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                          capture_output=True, text=True, check=False)
    return done.stderr


@pytest.mark.slow
def test_render_command_writes_an_mp4_with_video_and_audio(model_path: Path, speech_clip: Path, tmp_path: Path) -> None:
    out, still = tmp_path / "robot.mp4", tmp_path / "still.png"
    code = main(["-q", "render", str(speech_clip), "-o", str(out), "--model", str(model_path), "--skeleton",
                 "--still", str(still), "--still-at", "0.75"])
    assert code == 0
    info = _streams(out)
    assert re.search(r"Video: h264.*640x480.*25 fps", info), info
    assert re.search(r"Audio: aac.*44100 Hz", info), info
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == pytest.approx(CLIP_SECONDS * 25, abs=2) and seconds == pytest.approx(CLIP_SECONDS, abs=0.15)
    decoded = [frame for frame in imageio_ffmpeg.read_frames(str(out))][1:]  # first item is metadata
    video = np.stack([np.frombuffer(f, np.uint8).reshape(480, 640, 3) for f in decoded]).astype(np.int16)
    assert video.std() > 20
    motion = np.abs(np.diff(video, axis=0)).mean(axis=(1, 2, 3))
    assert motion.max() > 0.3  # robot and skeleton move during speech
    assert still.exists() and still.stat().st_size > 10_000


@pytest.mark.slow
def test_rendered_robot_gestures_in_speech_and_rests_in_the_pause(model_path: Path, iva19_dir: Path,
                                                                  tmp_path: Path) -> None:
    from gesture_robot.model import GestureModel

    samples, rate = soundfile.read(iva19_dir / "golden" / "synthetic_voice_44k.wav", dtype="int16")
    speech_s, pause_s = 1.5, 2.0
    clip = np.r_[samples[: int(speech_s * rate)], np.zeros(int(pause_s * rate), np.int16)]
    audio = tmp_path / "speech_then_pause.wav"
    soundfile.write(audio, clip, rate)
    robot = load_robot("nao_sim")
    result = render_video(audio, tmp_path / "small.mp4", GestureModel.load(model_path), robot,
                          RenderOptions(width=160, height=120, fps=20.0, progress=False))
    period = result.control_period_s
    speaking = result.commanded[int(0.6 / period):int(speech_s / period)]
    assert np.abs(speaking - robot.rest_pose).max() > 0.1           # arms gesture while speech is heard
    resting = result.present[-int(0.4 / period):]
    assert np.abs(resting - robot.rest_pose).max() < 0.03           # and are back at rest in the pause
    assert result.speech[: int(speech_s / period)].mean() > 0.5 and not result.speech[-10:].any()


def test_render_refuses_a_wrong_output_name(tmp_path: Path, capsys) -> None:
    code = main(["render", str(tmp_path / "x.wav"), "-o", str(tmp_path / "video.avi")])
    assert code == 2
    assert "does not end in .mp4" in capsys.readouterr().err


def test_render_to_a_folder_is_a_clear_error(model_path: Path, speech_clip: Path, tmp_path: Path, capsys) -> None:
    folder = tmp_path / "video.mp4"
    folder.mkdir()
    code = main(["-q", "render", str(speech_clip), "-o", str(folder), "--model", str(model_path)])
    assert code == 2
    assert "is a folder" in capsys.readouterr().err

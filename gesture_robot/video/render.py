"""Offline video of the simulated robot gesturing to a speech file, with the audio muxed in.

The whole utterance is known, so the model runs over all of it first (as speak mode does), and
the runtime's own control loop plays it on a virtual clock (`runtime.offline.OfflinePlayer`),
as fast as the CPU allows:

    audio -> model.generate -> positions (T, J, 3) at the model's fps
          -> Retargeter.sequence -> robot angles (T, n); speech activity per frame (webrtcvad)
          -> ControlLoop + GestureController + MotionLimiter at the configured control period
             (interpolation, rest-pose blending in silence, amplitude, every limit: the daemon's)
          -> MujocoBus.write_goals (sets the actuators' goals, steps the physics one period)
          -> a frame at the video rate (offscreen MuJoCo) -> ffmpeg (imageio-ffmpeg's binary),
             H.264 + the speech as AAC in one MP4.

With `skeleton=True` the model's own 3D output is drawn beside the robot (`video.skeleton`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Generator

import numpy as np

from gesture_robot.sim.world import SimError, SimWorld
from gesture_robot.video.captions import Captions
from gesture_robot.video.render_options import RenderOptions
from gesture_robot.video.skeleton import SkeletonDrawer, skeleton_to_world, widen_camera_for_skeleton

if TYPE_CHECKING:
    from gesture_robot.description import RobotDescription
    from gesture_robot.model.protocol import PoseModel

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RenderResult:
    path: Path
    frames: int
    duration_s: float
    commanded: np.ndarray  # (cycles, n) rad, what went to the bus at the control rate
    present: np.ndarray  # (cycles, n) rad, what the physics did
    speech: np.ndarray  # (cycles,) bool, the speech state each cycle acted on
    control_period_s: float


# ------------------------------------------------------------------------------- video
def _open_writer(out_path: Path, options: RenderOptions, audio_path: Path) -> "Generator[None, np.ndarray, None]":
    """imageio-ffmpeg's frame writer (a generator fed with `send(frame)`), started; H.264 + AAC.

    No `-shortest`: the frames cover the audio (ceil(duration x fps) of them, the last starting
    inside it), and `-shortest` ends the file at the audio's last AAC packet, which drops that
    last frame. The video may outlast the audio by less than one frame."""
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(out_path),
        (options.width, options.height),
        fps=options.fps,
        codec="libx264",
        quality=7,
        audio_path=str(audio_path),
        audio_codec="aac",
        macro_block_size=8,
        output_params=["-movflags", "+faststart"],
        ffmpeg_log_level="error",
    )
    writer.send(None)  # start ffmpeg
    return writer


def render_video(
    audio_path: str | Path,
    out_path: str | Path,
    model: "PoseModel",
    robot: "RobotDescription",
    options: RenderOptions | None = None,
    still_path: str | Path | None = None,
    still_at_s: float | None = None,
) -> RenderResult:
    """Render `audio_path` gestured by `model` on the simulated `robot` to an MP4 at `out_path`.

    `still_path` also saves one frame as PNG: the video frame nearest to `still_at_s` (default the
    middle of the file), which must lie inside the file so that a promised still is always written.
    Raises `AudioError` / `ConfigError` / `SimError` with what to fix.
    """
    from gesture_robot.audio import load_audio
    from gesture_robot.audio.vad import speech_per_frame_with
    from gesture_robot.errors import ConfigError
    from gesture_robot.paths import shown
    from gesture_robot.retarget import Retargeter
    from gesture_robot.retarget.neutral import stored_neutral
    from gesture_robot.runtime.offline import OfflinePlayer, Utterance
    from gesture_robot.sim.mujoco_bus import MujocoBus

    options = options if options is not None else RenderOptions()

    audio_path, out_path = Path(audio_path), Path(out_path)
    if out_path.is_dir():
        raise ConfigError(None, "--output", f"{out_path} is a folder", "give a file name such as robot.mp4")
    samples, sample_rate = load_audio(audio_path)
    duration_s = samples.size / sample_rate
    still_at_s = duration_s / 2 if still_at_s is None else still_at_s
    if still_path is not None and not 0.0 <= still_at_s <= duration_s:
        raise ConfigError(
            None,
            "--still-at",
            f"{still_at_s:g} s is outside {audio_path.name} (0 to {duration_s:.2f} s)",
            "give a time inside the speech file",
        )
    last_frame = max(int(math.ceil(duration_s * options.fps)) - 1, 0)
    still_frame = min(int(round(still_at_s * options.fps)), last_frame) if still_path is not None else -1
    log.info("render: %s (%.1f s) -> %s", audio_path, duration_s, out_path)
    model.bandwidth_guard().check(samples, sample_rate, shown(audio_path))
    positions = model.generate(samples, sample_rate, options.analysis_phases, where=shown(audio_path))
    period_s = options.config.control.control_period_s
    speaking = speech_per_frame_with(options.config.audio, samples, sample_rate, positions.shape[0], model.fps)
    if options.gesture_layer is not None:
        positions, speaking = options.gesture_layer(positions, speaking, samples, sample_rate)
    angles, _ = Retargeter.for_model(robot, model).sequence(positions)
    neutral = stored_neutral(model.provenance)
    utterance = Utterance(angles, speaking, model.fps, tuple(model.joint_names), model.mean_pose, neutral)
    drawer = None
    world = SimWorld(robot)
    skeleton_world = None
    if options.skeleton:
        skeleton_world = skeleton_to_world(positions, model.skeleton.up_axis, model.skeleton.facing)
        drawer = SkeletonDrawer(skeleton_world, model.fps, model.joint_names)
        widen_camera_for_skeleton(world, options.camera)
    world.camera_id(options.camera)  # a wrong camera name fails before any work
    captions = (
        Captions(world, options.camera, options.width, options.height, skeleton_world) if options.labels else None
    )
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SimError(f"cannot create the folder of {out_path} ({exc}); choose a writable place for -o") from exc
    bus = MujocoBus(robot, world, control_period_s=period_s)
    bus.open()
    player = OfflinePlayer(robot, bus, options.config, utterance, bus.read_positions(), simulated=True)
    cycles = player.cycle_count(duration_s)
    commanded = np.zeros((cycles, len(robot.joints)))
    present = np.zeros_like(commanded)
    speaking = np.zeros(cycles, dtype=bool)
    frames = 0
    try:
        writer = _open_writer(out_path, options, audio_path)
    except (OSError, RuntimeError) as exc:
        raise SimError(
            f"ffmpeg could not start writing {out_path} ({_first_line(exc)}); check that the folder is writable"
        ) from exc
    try:
        from tqdm import tqdm

        progress = tqdm(
            player.cycles(duration_s),
            total=cycles,
            desc="render",
            unit="cycle",
            disable=not options.progress,
            leave=False,
        )
        for cycle, now_s in progress:
            commanded[cycle], present[cycle] = player.loop.last_commanded, bus.read_positions()
            speaking[cycle] = player.loop.speaking
            while frames / options.fps <= now_s and frames / options.fps < duration_s:
                decorate = drawer.at(frames / options.fps) if drawer is not None else None
                frame = world.render(options.camera, options.width, options.height, decorate)
                if captions is not None:
                    frame = captions(frame, bool(speaking[cycle]))
                try:
                    writer.send(np.ascontiguousarray(frame))
                except (OSError, RuntimeError) as exc:  # ffmpeg exited: disk full, unwritable file
                    raise SimError(
                        f"ffmpeg stopped while writing {out_path} ({_first_line(exc)}); check the disk and the path"
                    ) from exc
                if frames == still_frame and still_path is not None:
                    _save_png(frame, Path(still_path))
                frames += 1
    finally:
        try:
            writer.close()
        except (OSError, RuntimeError) as exc:
            log.warning("ffmpeg did not finish %s cleanly: %s", out_path, exc)
        world.close()
    log.info("render: %d frames, %d control cycles -> %s", frames, cycles, out_path)
    return RenderResult(out_path, frames, duration_s, commanded, present, speaking, period_s)


def _first_line(exc: BaseException) -> str:
    """ffmpeg errors carry its whole command line and log; the user needs the first line."""
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def _save_png(frame: np.ndarray, path: Path) -> None:
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    plt.imsave(path, frame)

"""Offline video of the simulated robot gesturing to a speech file, with the audio muxed in.

Pipeline (the daemon's, run as fast as the CPU allows instead of in real time):

    audio -> model.generate -> positions (T, J, 3) at the model's fps
          -> Retargeter.sequence -> robot angles (T, n) at the model's fps
          -> GestureController at the control rate: linear interpolation between model frames,
             rest-pose blending while there is no speech (webrtcvad, as the daemon), amplitude,
             and its MotionLimiter (the only thing whose output reaches a bus)
          -> MujocoBus.write_goals
             (sets the actuators' goals and steps the physics one control period)
          -> a frame at the video rate (offscreen MuJoCo) -> ffmpeg (imageio-ffmpeg's binary),
             H.264 + the speech as AAC in one MP4.

With `skeleton=True` the model's own 3D output is drawn beside the robot as capsules, so a
viewer can compare what the network produced with what the robot could do.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Generator

import numpy as np

from gesture_robot.sim.world import SimError, SimWorld, mujoco

if TYPE_CHECKING:
    from gesture_robot.description import RobotDescription
    from gesture_robot.model import GestureModel

log = logging.getLogger(__name__)

#: Height of the gesture skeleton's hips above the floor and of its top above its hips (m): the
#: robot's own (torso at 0.333 m, hips 85 mm below it, top of the head at ~0.57 m).
SKELETON_HIPS_Z_M = 0.248
SKELETON_HEIGHT_M = 0.32
#: Where the skeleton stands: on the robot's right, so it shows on the left of the front view.
SKELETON_OFFSET_Y_M = -0.40
#: How far the cameras back off when the skeleton is shown too (m, along their view axis).
SKELETON_CAMERA_BACKOFF_M = 0.45
_BONE_RGBA = np.array([0.16, 0.45, 0.85, 1.0], dtype=np.float32)
_JOINT_RGBA = np.array([0.10, 0.22, 0.45, 1.0], dtype=np.float32)
_STAND_RGBA = np.array([0.45, 0.47, 0.50, 1.0], dtype=np.float32)


@dataclass(frozen=True)
class RenderOptions:
    """Video size and rate, camera, and the control loop's rate (Hz) and gesture amplitude."""

    width: int = 640
    height: int = 480
    fps: float = 25.0
    camera: str = "front"
    skeleton: bool = False
    control_rate_hz: float = 100.0
    amplitude: float = 1.0
    progress: bool = True


@dataclass(frozen=True)
class RenderResult:
    path: Path
    frames: int
    duration_s: float
    commanded: np.ndarray        # (cycles, n) rad, what went to the bus at the control rate
    present: np.ndarray          # (cycles, n) rad, what the physics did
    speech: np.ndarray           # (cycles,) bool, speech activity per control cycle
    control_period_s: float


# ------------------------------------------------------------------------------- planning
def speech_per_frame(samples: np.ndarray, sample_rate: int, n_frames: int, fps: float) -> np.ndarray:
    """(n_frames,) bool: the daemon's speech state (webrtcvad + hang-over) at each model frame."""
    from gesture_robot.audio.vad import SpeechActivity

    activity = SpeechActivity(sample_rate)
    hop = sample_rate / fps
    states = np.zeros(n_frames, dtype=bool)
    for i in range(n_frames):
        block = samples[int(round(i * hop)):int(round((i + 1) * hop))]
        states[i] = activity.push(block) if block.size else activity.speaking
    return states


def interpolate_frames(values: np.ndarray, fps: float, times_s: np.ndarray) -> np.ndarray:
    """(T, ...) at `fps` -> (len(times_s), ...) by linear interpolation, held past the ends."""
    position = np.clip(np.asarray(times_s) * fps, 0.0, values.shape[0] - 1)
    low = np.floor(position).astype(int)
    high = np.minimum(low + 1, values.shape[0] - 1)
    weight = (position - low).reshape(-1, *([1] * (values.ndim - 1)))
    return (1.0 - weight) * values[low] + weight * values[high]


def speech_per_cycle(speech_frames: np.ndarray, fps: float, cycles: int, control_period_s: float) -> np.ndarray:
    """(cycles,) bool: the per-model-frame speech state held over the control cycles it covers."""
    index = np.minimum((np.arange(cycles) * control_period_s * fps).astype(int), speech_frames.size - 1)
    return speech_frames[index]


# ------------------------------------------------------------------------------- skeleton
_AXES = {"x": 0, "y": 1, "z": 2}


def _axis_vector(signed_axis: str) -> np.ndarray:
    vector = np.zeros(3)
    vector[_AXES[signed_axis[-1].lower()]] = -1.0 if signed_axis.startswith("-") else 1.0
    return vector


def skeleton_to_world(positions: np.ndarray, up_axis: str, facing: str) -> np.ndarray:
    """(T, J, 3) in the model's frame -> (T, J, 3) m, standing beside the robot and facing +X.

    The model's `up_axis` becomes world +Z and its `facing` world +X (towards the front camera,
    like the robot); the first joint is taken as the root (hips), and the size is scaled so that
    the skeleton's median height above it is the robot's.
    """
    up, front = _axis_vector(up_axis), _axis_vector(facing)
    rotation = np.stack([front, np.cross(up, front), up])  # rows: world x, y, z in model coordinates
    world = np.asarray(positions, dtype=np.float64) @ rotation.T
    hips = world[:, :1, :]
    height = float(np.median(world[:, :, 2].max(axis=1) - hips[:, 0, 2]))
    scale = SKELETON_HEIGHT_M / height if height > 1e-9 else 1.0
    scaled = (world - hips.mean(axis=0, keepdims=True)) * scale
    return scaled + np.array([0.0, SKELETON_OFFSET_Y_M, SKELETON_HIPS_Z_M])


def skeleton_bones(reference_pose: np.ndarray) -> list[tuple[int, int]]:
    """(parent, child) index pairs: each joint hangs from the nearest joint listed before it.

    Skeletons from BVH files list joints depth-first (a parent before its children), so the
    nearest earlier joint is the parent for every limb; inside a hand it may pick a neighbouring
    finger's base, which only changes how the drawing looks, not what it shows.
    """
    bones = []
    for child in range(1, reference_pose.shape[0]):
        distances = np.linalg.norm(reference_pose[:child] - reference_pose[child], axis=1)
        bones.append((int(np.argmin(distances)), child))
    return bones


class SkeletonDrawer:
    """Adds one skeleton pose to a MuJoCo scene as capsules and spheres (no model geoms needed)."""

    def __init__(self, positions_world: np.ndarray, fps: float):
        self.positions = positions_world
        self.fps = fps
        self.bones = skeleton_bones(positions_world.mean(axis=0))
        self._pose = positions_world[0]

    def at(self, time_s: float) -> "SkeletonDrawer":
        self._pose = interpolate_frames(self.positions, self.fps, np.array([time_s]))[0]
        return self

    def __call__(self, scene: mujoco.MjvScene) -> None:
        identity = np.eye(3).reshape(-1)
        root = self._pose[0]
        self._add(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, 0.004, np.array([root[0], root[1], 0.0]), root, _STAND_RGBA)
        self._add(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, 0.06, np.array([root[0], root[1], 0.0]),
                  np.array([root[0], root[1], 0.004]), _STAND_RGBA)
        for parent, child in self.bones:
            self._add(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.007, self._pose[parent], self._pose[child], _BONE_RGBA)
        for point in self._pose:
            if scene.ngeom >= scene.maxgeom:
                return
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, 0.009), point,
                                identity, _JOINT_RGBA)
            scene.ngeom += 1


    @staticmethod
    def _add(scene: mujoco.MjvScene, kind: int, width: float, start: np.ndarray, end: np.ndarray,
             rgba: np.ndarray) -> None:
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, kind, np.zeros(3), np.zeros(3), np.eye(3).reshape(-1), rgba)
        mujoco.mjv_connector(geom, kind, width, start, end)
        scene.ngeom += 1


def widen_camera_for_skeleton(world: SimWorld, camera: str) -> None:
    """Move a fixed camera so that both the robot and the skeleton beside it are in view."""
    camera_id = world.camera_id(camera)
    view_axis = -world.model.cam_mat0[camera_id].reshape(3, 3)[:, 2]  # cameras look along -z
    midpoint_shift = np.array([0.0, SKELETON_OFFSET_Y_M / 2.0, 0.0])
    world.model.cam_pos[camera_id] += midpoint_shift - SKELETON_CAMERA_BACKOFF_M * view_axis


# ------------------------------------------------------------------------------- video
def _open_writer(out_path: Path, options: RenderOptions, audio_path: Path) -> "Generator[None, np.ndarray, None]":
    """imageio-ffmpeg's frame writer (a generator fed with `send(frame)`), started; H.264 + AAC."""
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(out_path), (options.width, options.height), fps=options.fps, codec="libx264", quality=7,
        audio_path=str(audio_path), audio_codec="aac", macro_block_size=8,
        output_params=["-shortest", "-movflags", "+faststart"], ffmpeg_log_level="error")
    writer.send(None)  # start ffmpeg
    return writer


def render_video(audio_path: str | Path, out_path: str | Path, model: "GestureModel", robot: "RobotDescription",
                 options: RenderOptions = RenderOptions(), still_path: str | Path | None = None,
                 still_at_s: float | None = None) -> RenderResult:
    """Render `audio_path` gestured by `model` on the simulated `robot` to an MP4 at `out_path`.

    `still_path` also saves one frame as PNG (at `still_at_s`, default the middle of the file).
    Raises `AudioError` / `ConfigError` / `SimError` with what to fix.
    """
    from gesture_robot.audio import load_audio
    from gesture_robot.control.controller import GestureController
    from gesture_robot.errors import ConfigError
    from gesture_robot.retarget import Retargeter
    from gesture_robot.sim.mujoco_bus import MujocoBus

    audio_path, out_path = Path(audio_path), Path(out_path)
    if out_path.is_dir():
        raise ConfigError(None, "--output", f"{out_path} is a folder", "give a file name such as robot.mp4")
    samples, sample_rate = load_audio(audio_path)
    duration_s = samples.size / sample_rate
    log.info("render: %s (%.1f s) -> %s", audio_path, duration_s, out_path)
    positions = model.generate(samples, sample_rate)
    angles, _ = Retargeter.for_skeleton(robot, model.joint_names).sequence(positions)
    period_s = 1.0 / options.control_rate_hz
    cycles = int(math.ceil(duration_s / period_s))
    speaking = speech_per_cycle(speech_per_frame(samples, sample_rate, angles.shape[0], model.fps),
                                model.fps, cycles, period_s)
    drawer = None
    world = SimWorld(robot)
    if options.skeleton:
        drawer = SkeletonDrawer(skeleton_to_world(positions, model.skeleton.up_axis, model.skeleton.facing), model.fps)
        widen_camera_for_skeleton(world, options.camera)
    world.camera_id(options.camera)  # a wrong camera name fails before any work
    still_at_s = duration_s / 2 if still_at_s is None else still_at_s
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SimError(f"cannot create the folder of {out_path} ({exc}); choose a writable place for -o") from exc
    bus = MujocoBus(robot, world, control_period_s=period_s)
    bus.open()
    controller = GestureController(robot, options.control_rate_hz, bus.read_positions(), options.amplitude,
                                   frame_fps=model.fps)
    controller.push_frames(angles, 0.0)
    commanded = np.zeros((cycles, len(robot.joints)))
    present = np.zeros_like(commanded)
    frames = 0
    try:
        writer = _open_writer(out_path, options, audio_path)
    except (OSError, RuntimeError) as exc:
        raise SimError(f"ffmpeg could not start writing {out_path} ({_first_line(exc)}); "
                       "check that the folder is writable") from exc
    try:
        from tqdm import tqdm

        for cycle in tqdm(range(cycles), desc="render", unit="cycle", disable=not options.progress, leave=False):
            controller.set_speaking(bool(speaking[cycle]))
            command = controller.step(cycle * period_s)
            bus.write_goals(command)
            commanded[cycle], present[cycle] = command, bus.read_positions()
            now_s = (cycle + 1) * period_s
            while frames / options.fps <= now_s and frames / options.fps < duration_s:
                decorate = drawer.at(frames / options.fps) if drawer is not None else None
                frame = world.render(options.camera, options.width, options.height, decorate)
                try:
                    writer.send(np.ascontiguousarray(frame))
                except (OSError, RuntimeError) as exc:  # ffmpeg exited: disk full, unwritable file
                    raise SimError(f"ffmpeg stopped while writing {out_path} ({_first_line(exc)}); "
                                   "check the disk and the path") from exc
                if still_path is not None and abs(frames / options.fps - still_at_s) < 0.5 / options.fps:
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

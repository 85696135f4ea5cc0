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
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Generator

import numpy as np

from gesture_robot.sim.world import SimError, SimWorld, mujoco

if TYPE_CHECKING:
    from gesture_robot.config import ControlSection
    from gesture_robot.description import RobotDescription
    from gesture_robot.model import GestureModel

log = logging.getLogger(__name__)

#: Height of the gesture skeleton's hips above the floor (m): the robot's (torso at 0.333 m, hips
#: 85 mm below it).
SKELETON_HIPS_Z_M = 0.248
#: Height of the skeleton's highest joint above its hips (m). That joint is the skull base ("Head")
#: of a BVH skeleton; with human proportions (shoulders at 0.76 of it) the shoulders then sit at
#: the robot's (0.433 m, 0.185 m above its hips) and the arms come out about as long as the
#: robot's, so the two can be compared pose for pose.
SKELETON_HEIGHT_M = 0.245
#: Where the skeleton stands: on the robot's right, so it shows on the left of the front view.
SKELETON_OFFSET_Y_M = -0.40
#: Where the captions naming the two figures stand: above the robot's head top (m above the floor).
ROBOT_HEAD_TOP_Z_M = 0.57
CAPTION_ABOVE_HEAD_M = 0.03
#: How far the cameras back off when the skeleton is shown too (m, along their view axis).
SKELETON_CAMERA_BACKOFF_M = 0.45
#: Radii (m) of body bones, finger bones and body joints, at the skeleton's robot-sized scale.
BONE_RADIUS_M = 0.007
FINGER_BONE_RADIUS_M = 0.0025
JOINT_RADIUS_M = 0.009
#: Radius of the head ball (m): a human head's (~10 cm) at the skeleton's scale, where the skull
#: base stands 63 cm above the hips (Trinity) and is drawn SKELETON_HEIGHT_M above them.
HEAD_RADIUS_M = 0.16 * SKELETON_HEIGHT_M
_HEAD_RGBA = np.array([0.16, 0.45, 0.85, 0.35], dtype=np.float32)
_BONE_RGBA = np.array([0.16, 0.45, 0.85, 1.0], dtype=np.float32)
_JOINT_RGBA = np.array([0.10, 0.22, 0.45, 1.0], dtype=np.float32)
_STAND_RGBA = np.array([0.45, 0.47, 0.50, 1.0], dtype=np.float32)


def _configured_control() -> "ControlSection":
    from gesture_robot.config import load_config

    return load_config().control


@dataclass(frozen=True)
class RenderOptions:
    """Video size and rate, camera, and the control settings (period, amplitude) the daemon's
    config gives, so a video shows what the daemon would do."""

    width: int = 640
    height: int = 480
    fps: float = 25.0
    camera: str = "front"
    skeleton: bool = False
    control: "ControlSection" = field(default_factory=_configured_control)
    progress: bool = True
    #: Captions drawn into the video: the speech state the controller is given (top left) and,
    #: with the skeleton, which figure is the model's output and which the robot.
    labels: bool = True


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


_NUMBERED = re.compile(r"^(?P<stem>[A-Za-z]+?)(?P<number>\d*)$")
_FINGER = re.compile(r"^(?P<side>Left|Right)(?P<palm>In)?Hand(?P<finger>Thumb|Index|Middle|Ring|Pinky)(?P<number>\d*)$")
_LIMB = re.compile(r"^(?P<side>Left|Right)(?P<part>Shoulder|Arm|ForeArm|Hand|UpLeg|Leg|Foot|ToeBase)$")
#: Each limb part hangs from the part before it; the first of each limb from the trunk ("chest" or "hips").
_LIMB_PARENT = {"Shoulder": "chest", "Arm": "Shoulder", "ForeArm": "Arm", "Hand": "ForeArm",
                "UpLeg": "hips", "Leg": "UpLeg", "Foot": "Leg", "ToeBase": "Foot"}


def _chain_top(names: set[str], stem: str) -> str | None:
    """The highest-numbered joint of a chain such as Spine, Spine1, Spine2 (None when absent)."""
    numbered = [(int(m["number"] or 0), name) for name in names
                if (m := _NUMBERED.match(name)) and m["stem"] == stem]
    return max(numbered)[1] if numbered else None


def _named_parent(name: str, names: set[str]) -> str | None:
    """The parent of `name` in the BVH naming shared by Trinity, Mixamo and Perception Neuron skeletons.

    None when the name follows none of those conventions (or its parent is not in the skeleton);
    the caller then falls back on geometry. Names matter because geometry misleads: a human elbow
    is often nearer to the spine than to its own shoulder.
    """
    hips = "Hips" if "Hips" in names else None
    chest = _chain_top(names, "Spine") or hips
    candidates: list[str | None]
    if (finger := _FINGER.match(name)) is not None:
        side, digit, number = finger["side"], finger["finger"], int(finger["number"] or 0)
        if finger["palm"]:
            candidates = [f"{side}Hand"]
        elif number > 1:
            candidates = [f"{side}Hand{digit}{number - 1}"]
        else:
            candidates = [f"{side}InHand{digit}", f"{side}Hand"]
    elif (limb := _LIMB.match(name)) is not None:
        parent = _LIMB_PARENT[limb["part"]]
        trunk = hips if limb["part"] in ("UpLeg", "Leg", "Foot", "ToeBase") else chest
        candidates = [trunk] if parent in ("chest", "hips") else [f"{limb['side']}{parent}", trunk]
    elif (chain := _NUMBERED.match(name)) is not None and chain["stem"] in ("Spine", "Neck"):
        number = int(chain["number"] or 0)
        previous = {0: None, 1: chain["stem"]}.get(number, f"{chain['stem']}{number - 1}")
        candidates = [previous] if previous else [hips if chain["stem"] == "Spine" else chest]
    elif name == "Head":
        candidates = [_chain_top(names, "Neck"), chest]
    else:
        candidates = []
    return next((c for c in candidates if c is not None and c in names and c != name), None)


def skeleton_bones(reference_pose: np.ndarray, joint_names: tuple[str, ...] | list[str] | None = None
                   ) -> list[tuple[int, int]]:
    """(parent, child) index pairs, one per joint but the first (the root).

    With `joint_names` in the usual BVH naming (Hips, Spine*, Neck*, Head, <Side>Shoulder / Arm /
    ForeArm / Hand, <Side>Hand<Finger><k>, legs) each joint hangs from its named parent. Joints
    with other names hang from the nearest joint listed before them (BVH lists a parent before
    its children), which is right for short chains but not for limbs of unknown skeletons.
    """
    names = list(joint_names) if joint_names is not None else []
    present = set(names)
    row = {name: index for index, name in enumerate(names)}
    bones = []
    for child in range(1, reference_pose.shape[0]):
        parent_name = _named_parent(names[child], present) if names else None
        if parent_name is not None:
            bones.append((row[parent_name], child))
            continue
        distances = np.linalg.norm(reference_pose[:child] - reference_pose[child], axis=1)
        bones.append((int(np.argmin(distances)), child))
    return bones


def _is_finger(name: str) -> bool:
    return _FINGER.match(name) is not None


class SkeletonDrawer:
    """Adds one skeleton pose to a MuJoCo scene as capsules and spheres (no model geoms needed).

    Body bones are drawn thick and finger bones thin, with no spheres at the finger joints, so a
    hand reads as a hand rather than a cluster of dots; a translucent ball on the Neck -> Head
    segment shows where the head is and where it points. The skeleton has no legs, so it stands on
    a thin pole from its hips to the floor.
    """

    def __init__(self, positions_world: np.ndarray, fps: float,
                 joint_names: tuple[str, ...] | list[str] | None = None) -> None:
        self.positions = positions_world
        self.fps = fps
        names = list(joint_names) if joint_names is not None else [""] * positions_world.shape[1]
        self.bones = skeleton_bones(positions_world.mean(axis=0), joint_names)
        self.fine = np.array([_is_finger(name) for name in names], dtype=bool)
        self.head = names.index("Head") if "Head" in names else None
        self.head_parent = next((parent for parent, child in self.bones if child == self.head), None)
        self._pose = positions_world[0]

    def at(self, time_s: float) -> "SkeletonDrawer":
        self._pose = interpolate_frames(self.positions, self.fps, np.array([time_s]))[0]
        return self

    def head_ball(self) -> tuple[np.ndarray, float] | None:
        """(centre (3,), radius) m of the head drawn at the current pose, None without a Head joint.

        The Head joint of BVH skeletons sits at the base of the skull, so the ball is centred a
        little beyond it along the neck's line, which also makes nods and turns visible.
        """
        if self.head is None or self.head_parent is None:
            return None
        neck = self._pose[self.head] - self._pose[self.head_parent]
        length = float(np.linalg.norm(neck))
        if length < 1e-6:
            return None
        return self._pose[self.head] + neck / length * 0.75 * HEAD_RADIUS_M, HEAD_RADIUS_M

    def __call__(self, scene: mujoco.MjvScene) -> None:
        root = self._pose[0]
        floor = np.array([root[0], root[1], 0.0])
        self._add(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, 0.004, floor, root, _STAND_RGBA)
        self._add(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, 0.06, floor, floor + np.array([0.0, 0.0, 0.004]), _STAND_RGBA)
        for parent, child in self.bones:
            width = FINGER_BONE_RADIUS_M if self.fine[child] else BONE_RADIUS_M
            self._add(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, width, self._pose[parent], self._pose[child], _BONE_RGBA)
        for point in self._pose[~self.fine]:
            self._sphere(scene, point, JOINT_RADIUS_M, _JOINT_RGBA)
        ball = self.head_ball()
        if ball is not None:
            self._sphere(scene, ball[0], ball[1], _HEAD_RGBA)

    @staticmethod
    def _sphere(scene: mujoco.MjvScene, centre: np.ndarray, radius: float, rgba: np.ndarray) -> None:
        if scene.ngeom >= scene.maxgeom:
            return
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius), centre,
                            np.eye(3).reshape(-1), rgba)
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


# ------------------------------------------------------------------------------- captions
_CAPTION_RGB = np.array([0.12, 0.14, 0.20], dtype=np.float32)
_SPEECH_RGB = np.array([0.85, 0.42, 0.05], dtype=np.float32)
_SILENCE_RGB = np.array([0.40, 0.42, 0.46], dtype=np.float32)


def text_image(text: str, height_px: int) -> np.ndarray:
    """(h, w) float32 coverage in 0..1 of `text` set in a sans-serif font `height_px` tall.

    Made once per caption with matplotlib's Agg canvas and pasted into every frame, because
    MuJoCo's offscreen renderer draws no text of its own.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(0.1 + 0.0075 * height_px * len(text), 0.02 * height_px), dpi=100)
    figure.patch.set_alpha(0.0)
    canvas = FigureCanvasAgg(figure)
    figure.text(0.5, 0.5, text, ha="center", va="center", fontsize=height_px * 0.72, color="black")
    canvas.draw()
    coverage = np.asarray(canvas.buffer_rgba())[..., 3].astype(np.float32) / 255.0
    rows, columns = np.nonzero(coverage > 0.02)
    if rows.size == 0:
        return np.zeros((1, 1), dtype=np.float32)
    return np.ascontiguousarray(coverage[rows.min():rows.max() + 1, columns.min():columns.max() + 1])


def paste_text(frame: np.ndarray, coverage: np.ndarray, top: int, centre_column: int | None, rgb: np.ndarray,
               left: int | None = None) -> None:
    """Blend text coverage (h, w) into an RGB uint8 frame in place, clipped at the frame's edges."""
    height, width = coverage.shape
    column = left if left is not None else int(centre_column) - width // 2
    r0, c0 = max(top, 0), max(column, 0)
    r1, c1 = min(top + height, frame.shape[0]), min(column + width, frame.shape[1])
    if r0 >= r1 or c0 >= c1:
        return
    alpha = coverage[r0 - top:r1 - top, c0 - column:c1 - column, None]
    region = frame[r0:r1, c0:c1].astype(np.float32)
    frame[r0:r1, c0:c1] = (region * (1.0 - alpha) + 255.0 * rgb * alpha).astype(np.uint8)


def project_to_pixel(world: SimWorld, camera: str, point: np.ndarray, width: int, height: int) -> tuple[int, int]:
    """(row, column) of a world point (m) in a frame of a named camera (MuJoCo's pinhole camera)."""
    camera_id = world.camera_id(camera)
    with world.lock:
        rotation = world.data.cam_xmat[camera_id].reshape(3, 3).copy()  # columns: right, up, backwards
        position = world.data.cam_xpos[camera_id].copy()
    local = rotation.T @ (np.asarray(point, dtype=np.float64) - position)
    focal = (height / 2.0) / math.tan(math.radians(float(world.model.cam_fovy[camera_id])) / 2.0)
    depth = max(-local[2], 1e-6)
    return int(round(height / 2.0 - focal * local[1] / depth)), int(round(width / 2.0 + focal * local[0] / depth))


class Captions:
    """Pastes the video's captions into each frame: speech state, and the two figures' names."""

    def __init__(self, world: SimWorld, options: RenderOptions, skeleton_world: np.ndarray | None) -> None:
        size = max(10, options.height // 30)
        margin = max(4, options.height // 60)
        self.margin = margin
        self.speech = text_image("\u25cf speech heard: gesturing", size)
        self.silence = text_image("\u25cb no speech: resting", size)
        self.names: list[tuple[np.ndarray, int, int]] = []
        if skeleton_world is not None:
            with world.lock:  # the widened camera's pose, before the first physics step computes it
                mujoco.mj_forward(world.model, world.data)
            # Above each figure's head: the skeleton's highest joint and the robot's head top.
            top = skeleton_world.mean(axis=0)
            skeleton_top = top[np.argmax(top[:, 2])] + np.array([0.0, 0.0, CAPTION_ABOVE_HEAD_M + HEAD_RADIUS_M])
            robot_top = np.array([0.0, 0.0, ROBOT_HEAD_TOP_Z_M + CAPTION_ABOVE_HEAD_M])
            for text, point in (("model's 3D joints", skeleton_top), ("robot", robot_top)):
                image = text_image(text, size)
                row, column = project_to_pixel(world, options.camera, point, options.width, options.height)
                self.names.append((image, row - image.shape[0], column))

    def __call__(self, frame: np.ndarray, speaking: bool) -> np.ndarray:
        frame = np.array(frame, copy=True)
        state, colour = (self.speech, _SPEECH_RGB) if speaking else (self.silence, _SILENCE_RGB)
        paste_text(frame, state, self.margin, None, colour, left=self.margin)
        for image, top, column in self.names:
            paste_text(frame, image, top, column, _CAPTION_RGB)
        return frame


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

    `still_path` also saves one frame as PNG: the video frame nearest to `still_at_s` (default the
    middle of the file), which must lie inside the file so that a promised still is always written.
    Raises `AudioError` / `ConfigError` / `SimError` with what to fix.
    """
    from gesture_robot.audio import load_audio
    from gesture_robot.audio.vad import speech_per_frame
    from gesture_robot.control.controller import GestureController
    from gesture_robot.errors import ConfigError
    from gesture_robot.retarget import Retargeter
    from gesture_robot.sim.mujoco_bus import MujocoBus

    audio_path, out_path = Path(audio_path), Path(out_path)
    if out_path.is_dir():
        raise ConfigError(None, "--output", f"{out_path} is a folder", "give a file name such as robot.mp4")
    samples, sample_rate = load_audio(audio_path)
    duration_s = samples.size / sample_rate
    still_at_s = duration_s / 2 if still_at_s is None else still_at_s
    if still_path is not None and not 0.0 <= still_at_s <= duration_s:
        raise ConfigError(None, "--still-at", f"{still_at_s:g} s is outside {audio_path.name} (0 to {duration_s:.2f} s)",
                          "give a time inside the speech file")
    last_frame = max(int(math.ceil(duration_s * options.fps)) - 1, 0)
    still_frame = min(int(round(still_at_s * options.fps)), last_frame) if still_path is not None else -1
    log.info("render: %s (%.1f s) -> %s", audio_path, duration_s, out_path)
    positions = model.generate(samples, sample_rate)
    angles, _ = Retargeter.for_skeleton(robot, model.joint_names).sequence(positions)
    period_s = options.control.control_period_s
    cycles = int(math.ceil(duration_s / period_s))
    speaking = speech_per_cycle(speech_per_frame(samples, sample_rate, angles.shape[0], model.fps),
                                model.fps, cycles, period_s)
    drawer = None
    world = SimWorld(robot)
    skeleton_world = None
    if options.skeleton:
        skeleton_world = skeleton_to_world(positions, model.skeleton.up_axis, model.skeleton.facing)
        drawer = SkeletonDrawer(skeleton_world, model.fps, model.joint_names)
        widen_camera_for_skeleton(world, options.camera)
    world.camera_id(options.camera)  # a wrong camera name fails before any work
    captions = Captions(world, options, skeleton_world) if options.labels else None
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SimError(f"cannot create the folder of {out_path} ({exc}); choose a writable place for -o") from exc
    bus = MujocoBus(robot, world, control_period_s=period_s)
    bus.open()
    controller = GestureController(robot, period_s, bus.read_positions(), options.control.amplitude,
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
                if captions is not None:
                    frame = captions(frame, bool(speaking[cycle]))
                try:
                    writer.send(np.ascontiguousarray(frame))
                except (OSError, RuntimeError) as exc:  # ffmpeg exited: disk full, unwritable file
                    raise SimError(f"ffmpeg stopped while writing {out_path} ({_first_line(exc)}); "
                                   "check the disk and the path") from exc
                if frames == still_frame:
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

"""Captions pasted into the video's frames: the speech state the controller acts on, and with
the skeleton which figure is the model's output and which the robot."""

from __future__ import annotations

import math

import numpy as np

from gesture_robot.sim.world import SimWorld, mujoco
from gesture_robot.video.skeleton import CAPTION_ABOVE_HEAD_M, HEAD_RADIUS_M, ROBOT_HEAD_TOP_Z_M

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
    return np.ascontiguousarray(coverage[rows.min() : rows.max() + 1, columns.min() : columns.max() + 1])


def paste_text(
    frame: np.ndarray,
    coverage: np.ndarray,
    top: int,
    centre_column: int | None,
    rgb: np.ndarray,
    left: int | None = None,
) -> None:
    """Blend text coverage (h, w) into an RGB uint8 frame in place, clipped at the frame's edges."""
    height, width = coverage.shape
    if left is not None:
        column = left
    elif centre_column is not None:
        column = int(centre_column) - width // 2
    else:
        raise ValueError("paste_text needs `left` or `centre_column`")
    r0, c0 = max(top, 0), max(column, 0)
    r1, c1 = min(top + height, frame.shape[0]), min(column + width, frame.shape[1])
    if r0 >= r1 or c0 >= c1:
        return
    alpha = coverage[r0 - top : r1 - top, c0 - column : c1 - column, None]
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

    def __init__(
        self, world: SimWorld, camera: str, width: int, height: int, skeleton_world: np.ndarray | None
    ) -> None:
        """Captions for frames of `width` x `height` from `camera`, sized to the frame; the figures'
        names only with the skeleton (`skeleton_world`, its joints over the video)."""
        size = max(10, height // 30)
        margin = max(4, height // 60)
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
                row, column = project_to_pixel(world, camera, point, width, height)
                self.names.append((image, row - image.shape[0], column))

    def __call__(self, frame: np.ndarray, speaking: bool) -> np.ndarray:
        frame = np.array(frame, copy=True)
        state, colour = (self.speech, _SPEECH_RGB) if speaking else (self.silence, _SILENCE_RGB)
        paste_text(frame, state, self.margin, None, colour, left=self.margin)
        for image, top, column in self.names:
            paste_text(frame, image, top, column, _CAPTION_RGB)
        return frame

"""What a video is (`RenderOptions`), with each default and its `gesture-robot render` help once.

Apart from `video.render` (numpy, MuJoCo) so that the command builds its parser from these fields
(`gesture_robot.option_fields`) without importing the renderer: `--help` shows the defaults here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

from gesture_robot.option_fields import option
from gesture_robot.sim import CAMERAS

if TYPE_CHECKING:
    import numpy as np

    from gesture_robot.config import DaemonConfig


def _daemon_config() -> DaemonConfig:
    """config/default.toml, read when an options object is made (not when the parser is built)."""
    from gesture_robot.config import load_config

    return load_config()


@dataclass(frozen=True)
class RenderOptions:
    """Video size and rate, camera, and the daemon's config (control period, amplitude, idle),
    so a video shows what the daemon would do."""

    width: int = option(640, "", cli=False)  # `--size WxH` (cli/render.py) sets both
    height: int = option(480, "", cli=False)
    fps: float = option(25.0, "video frames per second (20..60, default {default})")
    camera: str = option("front", "view (default: {default})", choices=CAMERAS)
    skeleton: bool = option(False, "also draw the model's 3D skeleton beside the robot")
    config: DaemonConfig = field(default_factory=_daemon_config)
    progress: bool = True
    #: Captions drawn into the video: the speech state the controller is given (top left) and,
    #: with the skeleton, which figure is the model's output and which the robot.
    labels: bool = option(True, "leave out the captions (speech state; with --skeleton, which figure is which)")
    #: Shifted analyses averaged (`model.steadied`); None: the recipe's, 1: the single analysis.
    analysis_phases: int | None = None
    #: (positions, speaking, samples, rate) -> (positions, speaking): the words' gestures laid over
    #: the model's poses before retargeting (`render --text`; `runtime.say`), None: audio only.
    gesture_layer: Callable[[np.ndarray, np.ndarray, np.ndarray, int], tuple[np.ndarray, np.ndarray]] | None = None

"""`gesture-robot render AUDIO -o OUT.mp4`: an offline video of the simulated robot gesturing."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import TYPE_CHECKING

from gesture_robot.cli.sampling_args import (
    add_sampling_arguments,
    add_threads_argument,
    apply_sampling,
    inference_threads,
)
from gesture_robot.option_fields import add_option_arguments, default_of, options_from_arguments
from gesture_robot.vendors import SIMULATED_ROBOT
from gesture_robot.video.render_options import RenderOptions

if TYPE_CHECKING:
    import numpy as np

    from gesture_robot.model.protocol import PoseModel
    from gesture_robot.runtime.speak import GestureLayer

log = logging.getLogger(__name__)

DESCRIPTION = """\
Render a video of the simulated robot (--robot: its robot file's own MJCF / URDF in MuJoCo; default
the NAO-like robot) gesturing to a speech file, with the speech muxed into the MP4. Runs the
daemon's pipeline offline and headless (MUJOCO_GL=egl, OSMesa where EGL is missing): model ->
retarget -> speech/rest blending -> safety limiter at the control rate -> MuJoCo physics; a frame
is drawn at the video rate.
--skeleton draws the model's own 3D output beside the robot, to compare what the network
produced with what the robot's joints and limits allowed."""

EPILOG = """\
examples:
  gesture-robot render speech.wav -o robot.mp4                       shipped demo model, front camera
  gesture-robot render speech.wav -o robot.mp4 --model iva19_trinity --skeleton --camera three_quarter
  gesture-robot render speech.wav -o robot.mp4 --still docs/render_frame.png --still-at 3.5
  gesture-robot render speech.wav --text speech.txt -o robot.mp4   gestures for its words too (aligned transcript)
  gesture-robot render speech.wav --text words.json -o robot.mp4   ... or timed words as they are
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("audio", type=Path, metavar="AUDIO", help="speech file: WAV, FLAC, OGG or MP3")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.mp4", help="the video to write")
    parser.add_argument(
        "--model",
        metavar="MODEL",
        help="a shipped model's name (`gesture-robot models` lists them) or a checkpoint from "
        "`import-iva19` or `train` (default: the shipped demo model)",
    )
    parser.add_argument(
        "--robot",
        default=SIMULATED_ROBOT,
        metavar="ROBOT",
        help=f"robot file (name in robots/ or path) whose limits apply (default: {SIMULATED_ROBOT})",
    )
    add_option_arguments(parser, RenderOptions)  # --fps, --camera, --skeleton, --no-labels
    width, height = default_of(RenderOptions, "width"), default_of(RenderOptions, "height")
    parser.add_argument("--size", metavar="WxH", help=f"video size in pixels (default {width}x{height})")
    parser.add_argument("--amplitude", type=float, help="gesture amplitude (default: config [control] amplitude)")
    parser.add_argument(
        "--rate", type=float, help="control rate in Hz (default: config [control] rate_hz, as the daemon)"
    )
    parser.add_argument("--config", type=Path, help="a TOML file overriding config/default.toml, as for `run`")
    parser.add_argument("--still", type=Path, metavar="OUT.png", help="also save one frame as PNG")
    parser.add_argument("--still-at", type=float, metavar="SECONDS", help="time of that frame (default: the middle)")
    add_threads_argument(parser)
    parser.add_argument(
        "--text",
        type=Path,
        metavar="FILE",
        help="the speech's transcript (.txt, aligned with the audio) or its timed words (.json: "
        '[{"word", "start_s", "end_s"}, ...]): add the gestures its words call for',
    )
    parser.add_argument(
        "--lexicon",
        type=Path,
        metavar="FILE",
        help="with --text: a gesture lexicon extending or replacing the shipped one (docs/words.md)",
    )
    parser.add_argument(
        "--exact",
        action="store_true",
        help="one analysis per frame, as the authors' pipeline (default: the recipe's steadied average)",
    )
    add_sampling_arguments(parser)


def _parse_size(text: str | None) -> tuple[int, int]:
    """--size WxH; not given: RenderOptions' width and height."""
    from gesture_robot.errors import ConfigError

    if text is None:
        return default_of(RenderOptions, "width"), default_of(RenderOptions, "height")
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError as exc:
        raise ConfigError(None, "--size", f"'{text}' is not WIDTHxHEIGHT", "give e.g. 640x480") from exc
    if not (64 <= width <= 1280 and 64 <= height <= 960) or width % 8 or height % 8:
        raise ConfigError(
            None, "--size", f"{width}x{height} is not supported", "use multiples of 8 from 64x64 up to 1280x960"
        )
    return width, height


def _check(args: argparse.Namespace) -> None:
    from gesture_robot.errors import ConfigError

    if args.output.suffix.lower() != ".mp4":
        raise ConfigError(None, "--output", f"{args.output} does not end in .mp4", "name the output OUT.mp4")
    if args.fps is not None and not 20.0 <= args.fps <= 60.0:
        raise ConfigError(None, "--fps", f"{args.fps} is outside 20..60", "give a video rate from 20 to 60")
    if args.still is not None and args.still.suffix.lower() != ".png":
        raise ConfigError(None, "--still", f"{args.still} does not end in .png", "name it OUT.png")


def _gesture_layer(args: argparse.Namespace, model: PoseModel) -> GestureLayer | None:
    """With --text: the words' gestures (`words.plan`), laid over the model's poses."""
    from gesture_robot.errors import ConfigError

    if args.text is None:
        if args.lexicon is not None:
            raise ConfigError(None, "--lexicon", "a lexicon needs the words", "add --text speech.txt")
        return None
    from gesture_robot.paths import shown
    from gesture_robot.words.lexicon import load_lexicon
    from gesture_robot.words.plan import UtteranceGestures, words_for_recording
    from gesture_robot.words.timed_words import read_text_file

    if args.text.suffix.lower() != ".json":
        read_text_file(args.text)  # an empty or non-UTF-8 transcript fails before any work
    gestures = UtteranceGestures(load_lexicon(args.lexicon), tuple(model.joint_names))

    def lay(
        positions: np.ndarray, speaking: np.ndarray, samples: np.ndarray, rate: int
    ) -> tuple[np.ndarray, np.ndarray]:
        words = words_for_recording(samples, rate, args.text, shown(args.audio))
        laid, speaking, hits = gestures.apply(positions, model.fps, speaking, words, samples, rate)
        print(
            f"{len(words.words)} words ({words.source}), {len(hits)} lexical gestures"
            + (f"; {words.reason}" if words.reason else "")
        )
        return laid, speaking

    return lay


def render_options(args: argparse.Namespace) -> RenderOptions:
    """The video the command line asks for: RenderOptions' defaults where a flag is not given, the
    config with --config, --rate and --amplitude; no words' layer yet (it needs the model)."""
    from gesture_robot.config import load_config
    from gesture_robot.model.steadied import phases_for

    _check(args)
    width, height = _parse_size(args.size)
    config = load_config(
        args.config,
        {"control.rate_hz": args.rate, "control.amplitude": args.amplitude},
        {"control.rate_hz": "--rate", "control.amplitude": "--amplitude"},
    )
    options: RenderOptions = options_from_arguments(
        RenderOptions,
        args,
        width=width,
        height=height,
        config=config,
        analysis_phases=phases_for(args.exact),
        progress=logging.getLogger().getEffectiveLevel() < logging.WARNING,
    )
    return options


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from gesture_robot.blas import use_threads
    from gesture_robot.description import load_robot
    from gesture_robot.model import load_model
    from gesture_robot.video.render import render_video

    options = render_options(args)
    threads = inference_threads(args, options.config)
    robot = load_robot(args.robot)
    use_threads(threads)
    model = apply_sampling(load_model(args.model), args)
    options = replace(options, gesture_layer=_gesture_layer(args, model))
    result = render_video(
        args.audio, args.output, model, robot, options, still_path=args.still, still_at_s=args.still_at
    )
    print(
        f"wrote {result.path}: {result.frames} frames at {options.fps:g} fps, {result.duration_s:.1f} s with audio"
        + (f"; still frame {args.still}" if args.still else "")
    )
    return 0

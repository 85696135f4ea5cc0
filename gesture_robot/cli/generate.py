"""`gesture-robot generate AUDIO -o OUT.npz`: 3D joint positions for a speech file (offline)."""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gesture_robot.cli.sampling_args import (
    add_sampling_arguments,
    add_threads_argument,
    apply_sampling,
    inference_threads,
    sampling_options,
)

if TYPE_CHECKING:
    from gesture_robot.audio.vad import SpeechPerFrame

log = logging.getLogger(__name__)

DESCRIPTION = """\
Compute co-speech gestures for a whole speech file with a gesture model: the model's feature
recipe is applied to the audio (resampled to the recipe's rate), then every 20 fps frame gets a
pose. Writes an .npz with
  positions    (frames, joints, 3) float32, in the model's skeleton units (cm for Trinity)
  joint_names  (joints,) names in the order of 'positions'
  fps          frames per second of 'positions'
  units, up_axis, facing   how to read the coordinates
and, with --plot, a PNG of the hand and head trajectories over time."""

EPILOG = """\
examples:
  gesture-robot generate speech.wav -o gestures.npz                     the shipped demo model
  gesture-robot generate speech.wav --model iva19_trinity -o g.npz --plot g.png   the authors' model
  python -c "import numpy as np; d = np.load('g.npz'); print(d['positions'].shape)"
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("audio", type=Path, metavar="AUDIO", help="speech file: WAV, FLAC, OGG or MP3")
    parser.add_argument(
        "--model",
        metavar="MODEL",
        help="a shipped model's name (`gesture-robot models` lists them) or a checkpoint from "
        "`import-iva19` or `train` (default: the shipped demo model)",
    )
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.npz", help="where to write")
    parser.add_argument(
        "--exact",
        action="store_true",
        help="one analysis per frame, as the authors' pipeline computes it (default: the "
        "recipe's steadied average over shifted analyses, where it asks for one)",
    )
    parser.add_argument("--plot", type=Path, metavar="OUT.png", help="also draw hand and head trajectories")
    add_threads_argument(parser)
    add_sampling_arguments(parser)


#: Audio read at once: the file is worked through block by block (the bandwidth guard's two
#: passes, then the features, the model's phases and the plot's speech spans in one pass), so
#: memory holds a few blocks of it, never the whole file (a 3-hour file costs what a minute does,
#: but for its features and poses). Any length gives the same output; shorter than the feature
#: extraction's 30 s blocks, so each phase's copies of a block stay small.
READ_BLOCK_SECONDS = 5.0


def run(args: argparse.Namespace) -> int:
    from gesture_robot.audio.loading import AudioReader
    from gesture_robot.audio.vad import SpeechPerFrame
    from gesture_robot.blas import use_threads
    from gesture_robot.errors import ConfigError
    from gesture_robot.model import load_model
    from gesture_robot.model.steadied import phases_for
    from gesture_robot.paths import resolve_model

    threads = inference_threads(args)
    if args.output.suffix != ".npz":
        raise ConfigError(None, "--output", f"{args.output} does not end in .npz", "name the output OUT.npz")
    sampling_options(args)  # a bad --temperature is refused before anything is read
    resolve_model(args.model)  # so is an unknown model name
    reader = AudioReader(args.audio)  # a bad file is refused before the model loads
    use_threads(threads)
    model = apply_sampling(load_model(args.model), args)
    block_samples = int(READ_BLOCK_SECONDS * reader.sample_rate)
    model.bandwidth_guard().check_blocks(lambda: reader.blocks(block_samples), reader.sample_rate, reader.where)
    speech = SpeechPerFrame(reader.sample_rate, model.fps) if args.plot else None
    started = time.perf_counter()
    positions = model.generate_blocks(
        _observed(reader.blocks(block_samples), speech), reader.sample_rate, phases_for(args.exact), where=reader.where
    )
    log.info("generated %d frames in %.3f s", positions.shape[0], time.perf_counter() - started)
    np.savez(
        args.output,
        positions=positions.astype(np.float32, copy=False),
        joint_names=np.array(model.joint_names),
        fps=np.float64(model.fps),
        units=model.skeleton.units,
        up_axis=model.skeleton.up_axis,
        facing=model.skeleton.facing,
    )
    print(
        f"wrote {args.output}: {positions.shape[0]} frames x {positions.shape[1]} joints at {model.fps:g} fps "
        f"({positions.shape[0] / model.fps:.2f} s)"
    )
    if args.plot and speech is not None:
        plot_trajectories(
            positions,
            model.joint_names,
            model.fps,
            args.plot,
            title=args.audio.name,
            units=model.skeleton.units,
            up_axis=model.skeleton.up_axis,
            facing=model.skeleton.facing,
            speech=speech.states(positions.shape[0]),
        )
        print(f"wrote {args.plot}")
    return 0


def _observed(blocks: Iterator[np.ndarray], speech: "SpeechPerFrame | None") -> Iterator[np.ndarray]:
    """The blocks, each also given to the plot's speech tracker (when there is a plot)."""
    for block in blocks:
        if speech is not None:
            speech.push(block)
        yield block


#: Joints the plot shows, found by name (first match, case-insensitive) in the model's skeleton.
PLOTTED_JOINTS: dict[str, tuple[str, ...]] = {
    "right hand": ("righthand", "rightwrist", "right_wrist", "r_wrist", "rwrist"),
    "left hand": ("lefthand", "leftwrist", "left_wrist", "l_wrist", "lwrist"),
    "head": ("head",),
}


def trajectory_joints(joint_names: tuple[str, ...] | list[str]) -> dict[str, int]:
    """Label -> joint index for the hands and the head, by name; skeletons without them get none."""
    lowered = [name.lower() for name in joint_names]
    found: dict[str, int] = {}
    for label, candidates in PLOTTED_JOINTS.items():
        for candidate in candidates:
            if candidate in lowered:
                found[label] = lowered.index(candidate)
                break
    return found


def axis_meanings(up_axis: str, facing: str) -> tuple[str, str, str]:
    """What + means along the skeleton's x, y and z, in the speaker's words ("+ up", "+ speaker's left").

    Model frames differ (Trinity: Y up, facing -Z, right arm at +X), so the plot says it instead of
    leaving a reader to guess which way is forward.
    """
    axes = {"x": 0, "y": 1, "z": 2}

    def vector(signed: str) -> np.ndarray:
        unit = np.zeros(3)
        unit[axes[signed[-1].lower()]] = -1.0 if signed.startswith("-") else 1.0
        return unit

    up, front = vector(up_axis), vector(facing)
    left = np.cross(up, front)
    meanings = []
    for axis in range(3):
        for direction, positive, negative in (
            (up, "up", "down"),
            (front, "forward", "backward"),
            (left, "speaker's left", "speaker's right"),
        ):
            if direction[axis]:
                meanings.append(f"+ {positive if direction[axis] > 0 else negative}")
                break
        else:
            meanings.append("")
    return meanings[0], meanings[1], meanings[2]


def plot_trajectories(
    positions: np.ndarray,
    joint_names: tuple[str, ...] | list[str],
    fps: float,
    path: Path,
    title: str = "",
    units: str = "cm",
    up_axis: str | None = None,
    facing: str | None = None,
    speech: np.ndarray | None = None,
) -> None:
    """One panel per axis (x, y, z) of the hands' and head's positions (T, J, 3) over time (s).

    `up_axis` / `facing` (the model's skeleton frame) let each panel say which way + points;
    `speech` (T,) bool shades the frames with speech. Skeletons whose joints are not named like
    hands and head get their three most moving joints.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.patches import Patch

    joints = trajectory_joints(joint_names)
    if not joints:
        most_moving = np.argsort(positions.std(axis=0).sum(axis=1))[::-1][:3]
        joints = {str(joint_names[i]): int(i) for i in most_moving}
    meanings = axis_meanings(up_axis, facing) if up_axis and facing else ("", "", "")
    seconds = np.arange(positions.shape[0]) / fps
    figure, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for axis_index, axis in enumerate(axes):
        if speech is not None:
            _shade_spans(axis, speech, fps)
        for label, joint in joints.items():
            axis.plot(seconds, positions[:, joint, axis_index], label=f"{label} ({joint_names[joint]})")
        meaning = f"\n{meanings[axis_index]}" if meanings[axis_index] else ""
        axis.set_ylabel(f"{'xyz'[axis_index]} ({units}){meaning}")
        axis.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    if speech is not None:
        handles.append(Patch(color=_SPEECH_COLOUR, label="speech heard (webrtcvad)"))
        labels.append("speech heard (webrtcvad)")
    figure.legend(
        handles, labels, loc="upper center", ncol=len(labels), fontsize=9, frameon=False, bbox_to_anchor=(0.5, 0.955)
    )
    figure.suptitle(f"hand and head positions{': ' + title if title else ''}")
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(0.0, max(seconds[-1], 1.0 / fps) if seconds.size else 1.0)
    figure.tight_layout(rect=(0, 0, 1, 0.93))
    figure.savefig(path, dpi=100)
    plt.close(figure)


_SPEECH_COLOUR = "#f2e6c9"


def _shade_spans(axis: Any, active: np.ndarray, fps: float) -> None:
    """Shade each run of True frames of `active` (T,) bool as a band over its time span (s)."""
    edges = np.flatnonzero(np.diff(np.r_[0, active.astype(np.int8), 0]))
    for start, stop in zip(edges[::2], edges[1::2]):
        axis.axvspan(start / fps, stop / fps, color=_SPEECH_COLOUR, zorder=0, lw=0)

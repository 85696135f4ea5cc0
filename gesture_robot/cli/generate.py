"""`gesture-robot generate AUDIO -o OUT.npz`: 3D joint positions for a speech file (offline)."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import numpy as np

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
  gesture-robot generate speech.wav --model iva19.pt -o g.npz --plot g.png
  python -c "import numpy as np; d = np.load('g.npz'); print(d['positions'].shape)"
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "generate", help="3D joint positions for a speech file (npz, optional PNG plot)",
        description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("audio", type=Path, metavar="AUDIO", help="speech file: WAV, FLAC, OGG or MP3")
    parser.add_argument("--model", type=Path, metavar="MODEL",
                        help="checkpoint from `import-iva19` or `train` (default: the shipped demo model)")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.npz", help="where to write")
    parser.add_argument("--plot", type=Path, metavar="OUT.png", help="also draw hand and head trajectories")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads for inference (default 1, as the daemon uses)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from gesture_robot.audio import load_audio
    from gesture_robot.errors import ConfigError
    from gesture_robot.model import GestureModel, load_default_model

    if args.threads < 1:
        raise ConfigError(None, "--threads", f"{args.threads} is not a thread count", "give 1 or more")
    if args.output.suffix != ".npz":
        raise ConfigError(None, "--output", f"{args.output} does not end in .npz", "name the output OUT.npz")
    torch.set_num_threads(args.threads)
    model = GestureModel.load(args.model) if args.model else load_default_model()
    samples, sample_rate = load_audio(args.audio)
    started = time.perf_counter()
    positions = model.generate(samples, sample_rate)
    log.info("generated %d frames in %.3f s", positions.shape[0], time.perf_counter() - started)
    np.savez(args.output, positions=positions.astype(np.float32), joint_names=np.array(model.joint_names),
             fps=np.float64(model.fps), units=model.skeleton.units, up_axis=model.skeleton.up_axis,
             facing=model.skeleton.facing)
    print(f"wrote {args.output}: {positions.shape[0]} frames x {positions.shape[1]} joints at {model.fps:g} fps "
          f"({positions.shape[0] / model.fps:.2f} s)")
    if args.plot:
        plot_trajectories(positions, model.joint_names, model.fps, args.plot, title=args.audio.name,
                          units=model.skeleton.units)
        print(f"wrote {args.plot}")
    return 0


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


def plot_trajectories(positions: np.ndarray, joint_names: tuple[str, ...] | list[str], fps: float,
                      path: Path, title: str = "", units: str = "cm") -> None:
    """One panel per axis (x, y, z) of the hands' and head's positions (T, J, 3) over time (s).

    Skeletons whose joints are not named like hands and head get their three most moving joints.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    joints = trajectory_joints(joint_names)
    if not joints:
        most_moving = np.argsort(positions.std(axis=0).sum(axis=1))[::-1][:3]
        joints = {str(joint_names[i]): int(i) for i in most_moving}
    seconds = np.arange(positions.shape[0]) / fps
    figure, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for axis_index, axis in enumerate(axes):
        for label, joint in joints.items():
            axis.plot(seconds, positions[:, joint, axis_index], label=f"{label} ({joint_names[joint]})")
        axis.set_ylabel(f"{'xyz'[axis_index]} ({units})")
        axis.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"hand and head trajectories{': ' + title if title else ''}")
    axes[-1].set_xlabel("time (s)")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)

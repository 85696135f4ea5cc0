"""`gesture-robot train`: train the paper's models on a dataset of speech audio + BVH motion."""

from __future__ import annotations

import argparse
from pathlib import Path

from gesture_robot.errors import GestureRobotError

DESCRIPTION = """\
Train a gesture model on a dataset: a folder of audio files and BVH files paired by file stem
(or a CSV manifest with 'audio' and 'bvh' columns). The files are split by name into train /
validation / test (--split), aligned from t = 0 and cut to the shorter stream.

Stages (Kucherenko et al., IVA 2019; settings from the authors' code):
  dae       the denoising motion autoencoder (MotionE + MotionD) on frames scaled by max |Y|
            (uncentred); Gaussian input noise of 0.05 x the data's global std, dropout keep 0.9,
            loss in skeleton units; Adam 1e-4, batch 128, 20 epochs, stop at 50 % above the best
  speech    SpeechE onto the frozen DAE representation: Adam 1e-3, batch 2048, up to 120 epochs
  all       dae, then speech (the default); writes SpeechE + MotionD to -o
  baseline  speech straight to raw (unnormalised) pose + velocity (the paper's baseline)
  sampler   the paper's future work: a mixture density model over MotionE's
            representation, conditioned on SpeechE's encoding and on its own recent draws,
            fitted onto the trained model at -o (or --base-model) and written to -o; the
            model then draws varied gestures (--seed, --temperature where it is used)

Presets (--preset): paper (default; the authors' train.py: 3 x FC 256, GRU 256, DAE on
positions + velocities) and published (the published Trinity model's shape: 2 x FC 256,
GRU 128, DAE on positions, bottleneck 112). Explicit options override the preset. Without
--bottleneck the DAE keeps the paper's ratio (325 of 384 inputs); a bottleneck as wide as the
DAE input is an error. Every training take also gets a copy with white noise mixed in (the
authors' `sox ... synth whitenoise vol 0.01`; --no-augment to skip); context windows are padded
with a room-noise frame (-60 dBFS), the background a live microphone hears.

SpeechE stops early when the validation loss has not improved for --patience epochs; every
stage keeps its best epoch. After every epoch a resumable state is saved atomically beside the model
(MODEL.dae.state, MODEL.speech.state, ...); if training is killed, run the same command with
--resume to lose at most the epoch in progress. A loss-curve PNG (MODEL_STEM.losses.png) is
written at the end. A GPU is used when there is one (--device to choose). Several GPUs or
machines: start the same command through torchrun (PyTorch DDP; gloo on CPUs, NCCL on GPUs).
"""

EPILOG = """\
examples:
  gesture-robot synth-corpus corpus/ && gesture-robot train corpus/ -o model.pt
  gesture-robot train trinity/ -o live.pt --future-frames 10 --recipe mfcc   0.5 s lookahead for live use
  gesture-robot train corpus/ -o model.pt --resume                          continue a killed run
  gesture-robot train corpus/ -o model.pt --stage dae --bottleneck 40       only the autoencoder
  gesture-robot train trinity/ -o pub.pt --preset published                 the published model's shape
  gesture-robot train corpus/ -o model.pt --stage speech                    then SpeechE on it
  gesture-robot train corpus/ -o base.pt --stage baseline                   the paper's baseline
  gesture-robot train corpus/ -o model.pt --stage sampler --mixtures 4      then sample varied gestures
  gesture-robot train corpus/ -o b.pt --stage sampler --base-model model.pt --keep-weights --persistence 0.9
                                                                            the same sampler, drawn otherwise
  gesture-robot train corpus/ -o corpus.fgd.pt --stage fgd-embedder        for evaluate --fgd-embedder
  torchrun --nproc_per_node 2 -m gesture_robot train corpus/ -o model.pt    2 processes (DDP)
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `TrainOptions` and `SamplerTrainOptions` (`model/train_options.py`, the one home of
    their defaults and help), plus the dataset, the output, --epochs and the DAE input switches."""
    from gesture_robot.model.train_options import SamplerTrainOptions, TrainOptions
    from gesture_robot.option_fields import add_option_arguments

    p.add_argument("dataset", type=Path, metavar="DATASET", help="folder of audio + .bvh pairs, or a CSV manifest")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL", help="model file to write (.pt)")
    velocities = p.add_mutually_exclusive_group()
    velocities.add_argument(
        "--dae-velocities",
        dest="dae_velocities",
        action="store_true",
        default=None,
        help="DAE on positions + velocities, interleaved per joint (the paper's input)",
    )
    velocities.add_argument(
        "--dae-positions",
        dest="dae_velocities",
        action="store_false",
        help="DAE on positions only (the published model's input)",
    )
    p.add_argument(
        "--epochs",
        type=int,
        default=None,
        metavar="N",
        help="maximum epochs of every stage (default: each stage's own)",
    )
    add_option_arguments(p, TrainOptions)
    add_option_arguments(p, SamplerTrainOptions)


def run(args: argparse.Namespace) -> int:
    from gesture_robot.model.train import train
    from gesture_robot.model.train_options import TrainOptions
    from gesture_robot.option_fields import options_from_arguments

    if args.output.suffix == "":
        raise GestureRobotError(f"-o {args.output}: give the model file a name with an extension, e.g. model.pt")
    if args.stage == "sampler":
        return _run_sampler(args)
    if args.keep_weights:
        raise GestureRobotError("--keep-weights sets a trained sampler's drawing settings; use it with --stage sampler")
    if args.stage == "fgd-embedder":
        return _run_fgd_embedder(args)
    epochs = {} if args.epochs is None else {"dae_epochs": args.epochs, "speech_epochs": args.epochs}
    options = options_from_arguments(TrainOptions, args, **epochs)
    result = train(options)
    for stage, history in result.histories.items():
        if history:
            best = min(history, key=lambda r: r.val_loss)
            print(f"{stage}: {len(history)} epochs, best validation loss {best.val_loss:.6f} at epoch {best.epoch}")
    if result.model_path is not None:
        print(f"saved {result.model_path}")
    else:
        print(f"DAE trained; now run: gesture-robot train {args.dataset} -o {args.output} --stage speech")
    if result.loss_plot is not None and result.loss_plot.exists():
        print(f"loss curves: {result.loss_plot}")
    return 0


def _run_fgd_embedder(args: argparse.Namespace) -> int:
    from gesture_robot.model.fgd_embedder import FgdEmbedderOptions, train_fgd_embedder

    shared = {
        name: getattr(args, name)
        for name in ("split", "seed", "threads", "device", "progress", "epochs")
        if getattr(args, name) is not None
    }  # the flags it shares; the others are not its own
    options = FgdEmbedderOptions(dataset=args.dataset, output=args.output, **shared)
    embedder = train_fgd_embedder(options)
    print(
        f"FGD embedder: {embedder.provenance['epochs']} epochs, validation reconstruction MSE "
        f"{embedder.provenance['validation_mse']:.4f} (normalised units)"
    )
    print(f"saved {args.output}")
    return 0


def _run_sampler(args: argparse.Namespace) -> int:
    from gesture_robot.model.sampling import SETTINGS
    from gesture_robot.model.train_options import SamplerTrainOptions
    from gesture_robot.model.train_sampler import set_drawing_settings, train_sampler
    from gesture_robot.option_fields import options_from_arguments

    if args.keep_weights:
        given = [name for name in SETTINGS if getattr(args, name) is not None]
        if not given:
            raise GestureRobotError(
                "--keep-weights changes drawing settings; give at least one of "
                + ", ".join("--" + name.replace("_", "-") for name in SETTINGS)
            )
        written = set_drawing_settings(options_from_arguments(SamplerTrainOptions, args), given)
        print(f"saved {written} (the sampler's weights kept; set: {', '.join(given)})")
        return 0
    epochs = {} if args.epochs is None else {"epochs": args.epochs}
    result = train_sampler(options_from_arguments(SamplerTrainOptions, args, **epochs))
    print(
        f"sampler: {len(result.history)} epochs, best validation NLL {result.best_validation_nll:.3f} nats/frame "
        f"(the regression as a Gaussian: {result.regression_validation_nll:.3f})"
    )
    print(f"saved {result.model_path}")
    return 0

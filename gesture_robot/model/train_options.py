"""Everything `gesture-robot train` can set, with its default and its help, written once.

The dataclasses below are the one home of every training default: `cli/train.py` builds its
options from their fields (`option(...)`, `gesture_robot.option_fields`, carries the flag, the
help and how a value is read), so a default changed here changes the command line, its help and
the Python API together. This module imports no torch, so building the parser stays light.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from gesture_robot.errors import GestureRobotError
from gesture_robot.model.sampling import PERSISTENCE_MIN_WEIGHT
from gesture_robot.option_fields import option, shared_with
from gesture_robot.ranges import SAMPLER_SETTING_RANGES

STAGES = ("all", "dae", "speech", "baseline")
#: DAE settings of the authors' motion_repr_learning/ae/config.yaml and utils/flags.py.
DAE_LEARNING_RATE = 1e-4  # `lr: 0.0001`
DAE_NOISE_FRACTION = 0.05  # `noise_variance: 0.05`, times one global std of the data
DAE_KEEP_PROBABILITY = 0.9  # `dropout_keep_prob: 0.9`, on every layer's input
DAE_STOP_ABOVE_BEST = 0.5  # `delta_for_early_stopping: 0.5`: stop at 50 % above the best
DAE_WEIGHT_DECAY = 0.0  # flags.py `weight_decay 0.0` (config.yaml leaves it disabled)
DAE_EPOCHS = 20  # flags.py `training_epochs 20`
DAE_BATCH = 128  # flags.py `batch_size 128`
#: SpeechE / baseline: the authors' train.py (`Adam(lr=0.001)`).
SPEECH_LEARNING_RATE = 1e-3
#: The sampler stage's settings (chosen on the synthetic corpus; `sampling.py` says what each does).
SAMPLER_EPOCHS = 60
SAMPLER_PATIENCE = 10


def _range_text(name: str) -> str:
    """A sampler setting's valid range as the help shows it (`ranges.SAMPLER_SETTING_RANGES`)."""
    low, high, _, _ = SAMPLER_SETTING_RANGES[name]
    return f"{low:g}..{high:g}"


def int_list(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"widths must be positive integers, got {text!r}")
    return values


def damage_chains(text: str) -> tuple[str, ...]:
    """Comma-separated damage chains ("8k,11k,8k+mulaw,mp3like"), each checked by `audio.degrade`."""
    from gesture_robot.audio.degrade import check_chain

    chains = tuple(chain.strip() for chain in text.split(",") if chain.strip())
    try:
        for chain in chains:
            check_chain(chain)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return chains


AUDIO_COPIES_HELP = (
    "comma-separated damage chains; a copy of every training take through each, same motion "
    "(8k, 11k: resampled through that rate; mulaw: 8-bit G.711; mp3like: a lossy codec's holes; "
    "'+' chains them, e.g. 8k+mulaw; default: none)"
)


def split_fractions(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected three numbers like 0.9,0.05,0.05 or 957,45,45, got {text!r}"
        ) from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers (train,validation,test), got {text!r}")
    return values[0], values[1], values[2]


@dataclass(frozen=True)
class Preset:
    """Network shapes `--preset` names; any explicit option overrides its value."""

    frame_widths: tuple[int, ...]
    gru_units: int
    dae_velocities: bool
    bottleneck: int | None  # None: the paper's 325/384 ratio of the DAE input width


PRESETS: dict[str, Preset] = {
    # The authors' train.py: three TimeDistributed Dense(256) layers and GRU(256); the paper's DAE
    # reads positions + velocities (Sec. 3.2) compressed 325 of 384.
    "paper": Preset(frame_widths=(256, 256, 256), gru_units=256, dae_velocities=True, bottleneck=None),
    # The published Trinity model that `import-iva19` reads: Dense 256 x 2, GRU 128, DAE 138 -> 112.
    "published": Preset(frame_widths=(256, 256), gru_units=128, dae_velocities=False, bottleneck=112),
}


@dataclass
class TrainOptions:
    """Everything `gesture-robot train` can set. None: from `preset`. Defaults: the authors' code."""

    dataset: Path
    output: Path
    stage: str = option(
        "all",
        "what to train (default: {default} = dae then speech; fgd-embedder: the dataset's "
        "motion embedding that `evaluate --fgd-embedder` measures FGD in)",
        choices=(*STAGES, "sampler", "fgd-embedder"),
    )
    preset: str = option(
        "paper",
        "network shapes: paper (3 x FC 256, GRU 256, DAE on positions + velocities; "
        "default) or published (2 x FC 256, GRU 128, DAE on positions, bottleneck 112)",
        choices=("paper", "published"),
    )
    recipe: str = option(
        "mfcc+prosody",
        "speech feature recipe: mfcc, spectrogram, prosody, mfcc+prosody, "
        "spectrogram+prosody, iva19_trinity (default: {default})",
    )
    past_frames: int = option(30, "past context frames (default {default} = 1.5 s)", metavar="N")
    future_frames: int = option(
        30,
        "future context frames = lookahead (default {default} = 1.5 s, as the paper; 10 suits live use)",
        metavar="N",
    )
    bottleneck: int | None = option(
        None,
        "width of the motion representation; must be below the DAE input width "
        "(default: the preset's, or 325/384 of the DAE input as the paper)",
        metavar="N",
    )
    dae_hidden: int | None = option(
        None, "one hidden tanh layer of N units each side of the bottleneck (default: none)", metavar="N"
    )
    #: DAE on positions + velocities (the paper) or positions; None: the preset's (`--dae-velocities`
    #: / `--dae-positions`, a pair of switches cli/train.py writes itself).
    dae_velocities: bool | None = option(None, "", cli=False)
    dae_epochs: int = option(DAE_EPOCHS, "DAE epochs (default {default})", metavar="N")
    speech_epochs: int = option(120, "maximum SpeechE / baseline epochs (default {default})", metavar="N")
    dae_batch: int = option(DAE_BATCH, "DAE batch size (default {default})", metavar="N")
    speech_batch: int = option(2048, "SpeechE batch size (default {default})", metavar="N")
    dae_learning_rate: float = option(
        DAE_LEARNING_RATE, "Adam learning rate of the DAE (default {default})", metavar="LR"
    )
    learning_rate: float = option(
        SPEECH_LEARNING_RATE,
        "Adam learning rate of SpeechE, the baseline and the sampler (default {default})",
        metavar="LR",
    )
    patience: int = option(
        10,
        "stop SpeechE / the baseline / the sampler after N epochs without a better validation loss (default {default})",
        metavar="N",
    )
    dae_stop_above_best: float = option(
        DAE_STOP_ABOVE_BEST,
        "stop the DAE once its validation loss is F above the best (default {default} = 50 %%)",
        metavar="F",
    )
    dae_keep_probability: float = option(
        DAE_KEEP_PROBABILITY,
        "DAE dropout: probability of keeping each layer input (default {default}; 1 = no dropout)",
        metavar="P",
    )
    dae_weight_decay: float = option(
        DAE_WEIGHT_DECAY,
        "L2 weight decay of the DAE's matrices, W x sum(w^2) / 2 (default {default}, as the authors)",
        metavar="W",
    )
    noise_fraction: float = option(
        DAE_NOISE_FRACTION,
        "DAE input noise std as a fraction of the normalised data's global std (default {default})",
        flag="--noise",
        metavar="F",
    )
    augment: bool = option(True, "no white-noise copy of the training takes (default: one copy each, as the authors)")
    audio_copies: tuple[str, ...] = option((), AUDIO_COPIES_HELP, parse=damage_chains, metavar="CHAINS")
    end_sites: bool = option(
        False,
        "BVH End Sites become joints of the model (the paper's Table 1 averages over "
        "64 nodes including them; `evaluate --joints paper64` needs them)",
    )
    frame_widths: tuple[int, ...] | None = option(
        None,
        "widths of SpeechE's per-frame layers (default: the preset's, 256,256,256 for paper)",
        metavar="W,W",
        parse=int_list,
    )
    gru_units: int | None = option(None, "SpeechE GRU units (default: the preset's, 256 for paper)", metavar="N")
    dropout: float = option(0.1, "SpeechE dropout (default {default})")
    chunk_frames: int = option(
        32,
        "SpeechE batches made of runs of N consecutive frames, whose per-frame layers "
        "run once per frame instead of once per window (about 4x faster on a CPU; default "
        "{default}; 1 = independent windows as in the paper)",
        metavar="N",
    )
    threads: int = option(0, "torch CPU threads (default: torch's choice; 1 is fastest on a busy machine)", metavar="N")
    split: tuple[float, float, float] = option(
        (0.9, 0.05, 0.05),
        "train,validation,test as fractions or file counts (default {default})",
        metavar="TR,VA,TE",
        parse=split_fractions,
    )
    seed: int = option(0, "seed for the split, initial weights, shuffling, noise")
    resume: bool = option(False, "continue from the saved state of a killed run")
    device: str = option("auto", "auto (GPU if any), cpu, cuda or cuda:N (default {default})")
    progress: bool = option(True, "no progress bars")
    skeleton_name: str = option("", "name recorded for the skeleton (default: from the dataset)")
    units: str = option("cm", "units of the BVH positions, recorded in the model (default {default})")
    up_axis: str = option("+y", "", cli=False)
    facing: str = option("-z", "", cli=False)
    extra_provenance: dict[str, Any] = option({}, "", cli=False)

    def with_preset(self) -> "TrainOptions":
        """A copy with every None filled from the preset (a bottleneck of None stays: it needs the data)."""
        if self.preset not in PRESETS:
            raise GestureRobotError(f"--preset must be one of {', '.join(PRESETS)}, not {self.preset!r}")
        preset = PRESETS[self.preset]
        return replace(
            self,
            frame_widths=tuple(self.frame_widths or preset.frame_widths),
            gru_units=self.gru_units if self.gru_units is not None else preset.gru_units,
            dae_velocities=(self.dae_velocities if self.dae_velocities is not None else preset.dae_velocities),
            bottleneck=self.bottleneck if self.bottleneck is not None else preset.bottleneck,
        )

    def check(self) -> None:
        if self.stage not in STAGES:
            raise GestureRobotError(f"--stage must be one of {', '.join(STAGES)}, not {self.stage!r}")
        for name in ("past_frames", "future_frames"):
            if getattr(self, name) < 0:
                raise GestureRobotError(f"--{name.replace('_', '-')} must be 0 or more, got {getattr(self, name)}")
        for name in ("dae_epochs", "speech_epochs", "dae_batch", "speech_batch", "patience", "chunk_frames"):
            if getattr(self, name) < 1:
                raise GestureRobotError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        for name in ("bottleneck", "gru_units"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise GestureRobotError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if not self.learning_rate > 0 or not self.dae_learning_rate > 0:
            raise GestureRobotError("--learning-rate and --dae-learning-rate must be > 0")
        if not 0 <= self.noise_fraction < 10 or not 0 <= self.dropout < 1:
            raise GestureRobotError("--noise must be between 0 and 10 and --dropout in [0, 1)")
        if not 0 < self.dae_keep_probability <= 1 or self.dae_weight_decay < 0 or not self.dae_stop_above_best > 0:
            raise GestureRobotError(
                "--dae-keep-probability must be in (0, 1], --dae-weight-decay >= 0 and --dae-stop-above-best > 0"
            )

    def dae_input_width(self, n_joints: int) -> int:
        return n_joints * (6 if self.dae_velocities else 3)

    def resolved_bottleneck(self, n_joints: int) -> int:
        """The bottleneck for this skeleton; one as wide as the DAE input compresses nothing: an error."""
        width = self.dae_input_width(n_joints)
        from gesture_robot.model.autoencoder import default_bottleneck

        bottleneck = self.bottleneck if self.bottleneck is not None else default_bottleneck(width)
        if bottleneck >= width:
            raise GestureRobotError(
                f"--bottleneck {bottleneck} is not narrower than the DAE input ({n_joints} joints x "
                f"{'6 (positions + velocities)' if self.dae_velocities else '3 (positions)'} = {width}); a "
                f"bottleneck that wide learns nothing about motion; give --bottleneck below {width} "
                f"(the paper keeps 325 of 384: {default_bottleneck(width)} here)"
            )
        return bottleneck


@dataclass
class SamplerTrainOptions:
    """What `--stage sampler` takes. `base_model`: the trained SpeechE + MotionD (default: `output`).

    The options it shares with `TrainOptions` (learning rate, patience, split, seed, threads,
    resume, device, progress) take `TrainOptions`' defaults, so one flag means one thing."""

    dataset: Path
    output: Path
    base_model: Path | None = option(
        None,
        "with --stage sampler: the trained model to fit the sampler onto, a file or a shipped model's name "
        "(default: -o)",
        metavar="MODEL",
    )
    components: int = option(
        4, "with --stage sampler: mixture components per frame (default {default})", flag="--mixtures", metavar="K"
    )
    hidden_widths: tuple[int, ...] = option((128, 128), "", cli=False)
    epochs: int = option(SAMPLER_EPOCHS, "", cli=False)
    batch_size: int = option(256, "", cli=False)
    learning_rate: float = option(SPEECH_LEARNING_RATE, "", cli=False)
    patience: int = option(SAMPLER_PATIENCE, "", cli=False)
    history_noise: float = option(
        0.02, "with --stage sampler: noise std on the history while training (default {default})", metavar="S"
    )
    smoothing: float = option(
        0.0,
        "with --stage sampler: low-pass the draws before MotionD, y += (1 - S)(z - y), "
        f"{_range_text('smoothing')} (default 0: none; 0.5 damps SpeechE's frame jitter with one frame of lag)",
        metavar="S",
    )
    spread: float = option(
        1.0,
        f"with --stage sampler: multiply every learned sigma by F when drawing, {_range_text('spread')} "
        "(default {default}; free-running draws of a teacher-forced model come out less varied "
        "than the data)",
        metavar="F",
    )
    persistence: float = option(
        0.0,
        "with --stage sampler: keep the previous frame's mixture component with "
        f"probability P when drawing, {_range_text('persistence')} (default 0: a new choice every frame; a movement "
        "spans frames)",
        metavar="P",
    )
    persistence_min_weight: float = option(
        PERSISTENCE_MIN_WEIGHT,
        "with --stage sampler: give a kept component up once the network weights it below W, "
        f"{_range_text('persistence_min_weight')} (default {{default}}; higher: a movement ends sooner "
        "where speech stops)",
        metavar="W",
    )
    keep_weights: bool = option(
        False,
        "with --stage sampler: fit nothing and read no data; write the model at --base-model (default -o) to -o "
        "with its trained sampler's weights and only the drawing settings given here changed (--smoothing, "
        "--spread, --persistence, --persistence-min-weight act only when drawing)",
    )
    audio_copies: tuple[str, ...] = option((), "", cli=False)
    split: tuple[float, float, float] = shared_with(TrainOptions, "split")
    seed: int = shared_with(TrainOptions, "seed")
    threads: int = shared_with(TrainOptions, "threads")
    resume: bool = shared_with(TrainOptions, "resume")
    device: str = shared_with(TrainOptions, "device")
    progress: bool = shared_with(TrainOptions, "progress")

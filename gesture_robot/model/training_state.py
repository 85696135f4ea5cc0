"""Resumable training state: everything needed to continue a stage after a kill, saved atomically.

One file per stage (`MODEL.dae.state`, `MODEL.speech.state`, `MODEL.baseline.state`) holds the
network and optimiser after the last finished epoch, the best weights so far, the loss history and
the early-stopping counter. It is written to a temporary file in the same folder, flushed to disk,
then renamed over the old one, so a kill at any moment leaves either the previous epoch's state or
the new one, never half a file. Shuffling and noise are seeded from (seed, epoch), so a resumed
run repeats exactly what the killed one would have done.
"""

from __future__ import annotations

import io
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch

from gesture_robot.atomic_file import atomic_output
from gesture_robot.errors import CheckpointError

log = logging.getLogger(__name__)

#: Bumped when the layout of a state file changes; older readers refuse newer files.
STATE_FORMAT_VERSION = 1
_MAGIC = "gesture-robot-training-state"


@dataclass
class EpochRecord:
    """Losses of one finished epoch (mean per item, the stage's loss units)."""

    epoch: int
    train_loss: float
    val_loss: float
    seconds: float


@dataclass
class TrainingState:
    """The state of one stage after `epochs_done` finished epochs.

    `options` is a plain dict of the settings that must not change across a resume (stage,
    sizes, seed, learning rate, dataset fingerprint); `resume` refuses a state whose options differ.
    """

    stage: str
    options: dict[str, Any]
    epochs_done: int = 0
    model_state: dict[str, torch.Tensor] = field(default_factory=dict)
    optimizer_state: dict[str, Any] = field(default_factory=dict)
    best_state: dict[str, torch.Tensor] = field(default_factory=dict)
    best_val_loss: float = float("inf")
    best_epoch: int = 0
    epochs_without_improvement: int = 0
    history: list[EpochRecord] = field(default_factory=list)
    finished: bool = False

    def to_payload(self) -> dict[str, Any]:
        payload = asdict(self)
        payload["history"] = [asdict(r) for r in self.history]
        payload["magic"] = _MAGIC
        payload["format_version"] = STATE_FORMAT_VERSION
        return payload


def state_path_for(model_path: str | Path, stage: str) -> Path:
    """Where the resumable state of `stage` lives for a model written to `model_path`."""
    model_path = Path(model_path)
    return model_path.with_name(f"{model_path.name}.{stage}.state")


def atomic_torch_save(obj: Any, path: str | Path) -> None:
    """`torch.save` to a temporary file beside `path`, fsync, then rename over `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    with atomic_output(path) as handle:
        handle.write(buffer.getbuffer())


def save_state(state: TrainingState, path: str | Path) -> None:
    """Write `state` atomically (see module docstring)."""
    atomic_torch_save(state.to_payload(), path)


def load_state(path: str | Path) -> TrainingState:
    """Read a state file; a truncated, corrupt, foreign or newer file is a `CheckpointError`."""
    path = Path(path)
    fix = f"delete {path} and train again without --resume"
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no training state to resume from; train without --resume") from None
    except Exception as exc:  # torch raises many types for a damaged zip / pickle
        raise CheckpointError(f"{path}: not a readable training state (truncated or corrupt: "
                              f"{type(exc).__name__}); {fix}") from None
    if not isinstance(payload, dict) or payload.get("magic") != _MAGIC:
        raise CheckpointError(f"{path}: not a gesture-robot training state; {fix}")
    version = payload.get("format_version")
    if not isinstance(version, int) or version > STATE_FORMAT_VERSION:
        raise CheckpointError(f"{path}: training state format {version} is newer than this gesture-robot "
                              f"understands ({STATE_FORMAT_VERSION}); upgrade gesture-robot or {fix}")
    try:
        history = [EpochRecord(**record) for record in payload["history"]]
        return TrainingState(
            stage=str(payload["stage"]), options=dict(payload["options"]),
            epochs_done=int(payload["epochs_done"]), model_state=payload["model_state"],
            optimizer_state=payload["optimizer_state"], best_state=payload["best_state"],
            best_val_loss=float(payload["best_val_loss"]), best_epoch=int(payload["best_epoch"]),
            epochs_without_improvement=int(payload["epochs_without_improvement"]),
            history=history, finished=bool(payload["finished"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: training state is missing or has a bad field ({exc}); {fix}") from None


def check_same_options(state: TrainingState, options: dict[str, Any], path: str | Path) -> None:
    """Refuse to resume a state written with different settings (it would mix two trainings)."""
    differing = sorted(k for k in set(state.options) | set(options) if state.options.get(k) != options.get(k))
    if differing:
        detail = ", ".join(f"{k}: saved {state.options.get(k)!r}, now {options.get(k)!r}" for k in differing)
        raise CheckpointError(f"{path}: cannot resume, the training state was written with other settings "
                              f"({detail}); rerun with the same settings, or without --resume to start over")

"""One training stage: seeded epochs, early stopping, resumable state, several processes (DDP).

The loop knows nothing about speech or motion. A stage gives it a network, a loss and two
`BatchSource`s; it returns the `TrainingState` whose `best_state` holds the weights with the
lowest validation loss (already loaded into the network when `fit` returns). Sections:

Resumable state. One file per stage (`MODEL.dae.state`, `MODEL.speech.state`,
`MODEL.baseline.state`) holds the network and optimiser after the last finished epoch, the best
weights so far, the loss history and the early-stopping counter. It is written to a temporary
file in the same folder, flushed to disk, then renamed over the old one, so a kill at any moment
leaves either the previous epoch's state or the new one, never half a file. Shuffling and noise
are seeded from (seed, epoch), so a resumed run repeats exactly what the killed one would have done.

Several processes, GPUs or machines through `torchrun` (PyTorch DistributedDataParallel).
`gesture-robot train` runs as one process by default. Started by `torchrun` (which sets RANK,
WORLD_SIZE, LOCAL_RANK, MASTER_ADDR and MASTER_PORT) it joins a process group instead: gloo on
CPUs, NCCL on GPUs. Every rank holds the same network (DDP averages the gradients), takes its
share of each global batch, computes the same validation loss and so takes the same
early-stopping decisions; only rank 0 writes files.
"""

from __future__ import annotations

import copy
import io
import logging
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import torch
import torch.distributed as dist
from torch import nn
from tqdm import tqdm

from gesture_robot.atomic_file import atomic_output
from gesture_robot.errors import CheckpointError, GestureRobotError

log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------------- processes (DDP)
@dataclass(frozen=True)
class DistributedContext:
    """Who this process is among the training processes, and the device it computes on."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        """Rank 0 writes checkpoints, plots and progress bars."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    def mean_over_ranks(self, total: float, count: float) -> float:
        """sum(total) / sum(count) over all ranks (one value on every rank)."""
        if not self.distributed:
            return total / max(count, 1.0)
        both = torch.tensor([total, count], dtype=torch.float64, device=self._reduce_device())
        dist.all_reduce(both, op=dist.ReduceOp.SUM)
        return float(both[0] / both[1].clamp(min=1.0))

    def sync_buffers(self, module: nn.Module) -> None:
        """Copy rank 0's buffers (BatchNorm running statistics) to every rank.

        DDP broadcasts buffers at the start of each training forward, so after the last batch of
        an epoch each rank holds statistics updated by its own share; validation and checkpoints
        need the same values everywhere.
        """
        if not self.distributed:
            return
        for buffer in module.buffers():
            dist.broadcast(buffer.data, src=0)

    def barrier(self) -> None:
        if self.distributed:
            dist.barrier()

    def _reduce_device(self) -> torch.device:
        # NCCL only reduces CUDA tensors; gloo takes CPU tensors.
        return self.device if dist.get_backend() == "nccl" else torch.device("cpu")


def pick_device(request: str = "auto", local_rank: int = 0) -> torch.device:
    """`auto`: this process's GPU when CUDA is available, else the CPU. Or `cpu`, `cuda`, `cuda:N`."""
    if request == "auto":
        return torch.device(f"cuda:{local_rank}") if torch.cuda.is_available() else torch.device("cpu")
    device = torch.device(request)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise GestureRobotError(f"device {request!r} asked for, but CUDA is not available here; use --device cpu")
    if device.type == "cuda" and device.index is None:
        device = torch.device(f"cuda:{local_rank}")
    return device


def setup_distributed(device_request: str = "auto") -> DistributedContext:
    """Join the torchrun process group if there is one; a single-process context otherwise."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = pick_device(device_request, local_rank)
    if world_size > 1 and not dist.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group(backend=backend)
        log.info("rank %d of %d joined the %s process group on %s", rank, world_size, backend, device)
    return DistributedContext(rank=rank, world_size=world_size, local_rank=local_rank, device=device)


def shutdown_distributed(context: DistributedContext) -> None:
    if context.distributed and dist.is_initialized():
        dist.destroy_process_group()


def wrap_for_training(module: nn.Module, context: DistributedContext) -> nn.Module:
    """The module DDP-wrapped when several ranks train (it broadcasts rank 0's weights now)."""
    if not context.distributed:
        return module
    device_ids = [context.device.index] if context.device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(module, device_ids=device_ids)


def rank_share(global_batch: torch.Tensor, context: DistributedContext) -> torch.Tensor:
    """This rank's items of one global batch of indices: every world_size-th, from `rank`."""
    return global_batch[context.rank :: context.world_size]


# ------------------------------------------------------------------------------------- resumable state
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
        raise CheckpointError(
            f"{path}: not a readable training state (truncated or corrupt: {type(exc).__name__}); {fix}"
        ) from None
    if not isinstance(payload, dict) or payload.get("magic") != _MAGIC:
        raise CheckpointError(f"{path}: not a gesture-robot training state; {fix}")
    version = payload.get("format_version")
    if not isinstance(version, int) or version > STATE_FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: training state format {version} is newer than this gesture-robot "
            f"understands ({STATE_FORMAT_VERSION}); upgrade gesture-robot or {fix}"
        )
    try:
        history = [EpochRecord(**record) for record in payload["history"]]
        return TrainingState(
            stage=str(payload["stage"]),
            options=dict(payload["options"]),
            epochs_done=int(payload["epochs_done"]),
            model_state=payload["model_state"],
            optimizer_state=payload["optimizer_state"],
            best_state=payload["best_state"],
            best_val_loss=float(payload["best_val_loss"]),
            best_epoch=int(payload["best_epoch"]),
            epochs_without_improvement=int(payload["epochs_without_improvement"]),
            history=history,
            finished=bool(payload["finished"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: training state is missing or has a bad field ({exc}); {fix}") from None


def check_same_options(state: TrainingState, options: dict[str, Any], path: str | Path) -> None:
    """Refuse to resume a state written with different settings (it would mix two trainings)."""
    differing = sorted(k for k in set(state.options) | set(options) if state.options.get(k) != options.get(k))
    if differing:
        detail = ", ".join(f"{k}: saved {state.options.get(k)!r}, now {options.get(k)!r}" for k in differing)
        raise CheckpointError(
            f"{path}: cannot resume, the training state was written with other settings "
            f"({detail}); rerun with the same settings, or without --resume to start over"
        )


# ------------------------------------------------------------------------------------- the epoch loop
class BatchSource(Protocol):
    """Items (frames or context windows) addressed by index; `batch` builds tensors on `device`."""

    def __len__(self) -> int: ...

    def batch(self, indices: torch.Tensor, device: torch.device) -> tuple[torch.Tensor, ...]: ...


class TensorSource:
    """Items that are rows of same-length tensors (e.g. motion frames and their targets)."""

    def __init__(self, *tensors: torch.Tensor):
        if not tensors or any(len(t) != len(tensors[0]) for t in tensors):
            raise ValueError("TensorSource needs one or more tensors with the same number of rows")
        self.tensors = tensors

    def __len__(self) -> int:
        return len(self.tensors[0])

    def batch(self, indices: torch.Tensor, device: torch.device) -> tuple[torch.Tensor, ...]:
        return tuple(t[indices].to(device, non_blocking=True) for t in self.tensors)


class StageOptions(Protocol):
    """The options of a stage that is a `train --stage` run of its own (the sampler's, the FGD
    embedder's): its optimisation settings under `StageSettings`' own names, where its model is
    written, the device and whether a progress bar shows: fields of the stage's options dataclass."""

    output: Path
    device: str
    progress: bool

    epochs: int
    batch_size: int
    learning_rate: float
    patience: int
    seed: int


#: The `StageOptions` fields that are `StageSettings` fields of the same names.
STAGE_OPTION_SETTINGS = ("epochs", "batch_size", "learning_rate", "patience", "seed")


#: loss(network, batch tensors, training) -> scalar mean loss over the batch's items.
LossFunction = Callable[[nn.Module, tuple[torch.Tensor, ...], bool], torch.Tensor]


@dataclass(frozen=True)
class StageSettings:
    """Optimisation settings of a stage and its two early-stopping rules (either may be off).

    `patience`: stop after that many epochs without a better validation loss (None: off).
    `stop_above_best`: stop once the validation loss exceeds the best by this fraction (the
    authors' DAE: 0.5, i.e. `(new - best) / best > 0.5`; None: off). The best epoch's weights
    are kept either way.
    """

    name: str
    epochs: int
    batch_size: int
    learning_rate: float = 1e-3
    patience: int | None = 10
    seed: int = 0
    min_delta: float = 0.0  # an improvement must beat the best by more than this
    eval_batch_size: int = 0  # items per validation batch; 0 = batch_size (memory stays the same)
    stop_above_best: float | None = None

    @classmethod
    def of(cls, name: str, options: StageOptions) -> StageSettings:
        """The settings of stage `name` as its options give them (patience-stopped, no other rule)."""
        return cls(name=name, **{key: getattr(options, key) for key in STAGE_OPTION_SETTINGS})

    def options(self) -> dict[str, Any]:
        options = {
            "stage": self.name,
            "batch_size": self.batch_size,
            "learning_rate": self.learning_rate,
            "patience": self.patience,
            "seed": self.seed,
            "min_delta": self.min_delta,
        }
        if self.stop_above_best is not None:
            options["stop_above_best"] = self.stop_above_best
        return options


def _epoch_seed(seed: int, epoch: int, rank: int = 0) -> int:
    # Distinct, reproducible streams per (seed, epoch, rank) so a resumed epoch repeats exactly.
    return (seed * 1_000_003 + epoch * 7_919 + rank * 104_729) % (2**63)


def _start_or_resume(
    settings: StageSettings, options: dict[str, Any], state_path: Path | None, resume: bool
) -> TrainingState:
    if resume and state_path is not None and state_path.exists():
        state = load_state(state_path)
        check_same_options(state, options, state_path)
        log.info(
            "%s: resuming after epoch %d (best validation loss %.6g at epoch %d)",
            settings.name,
            state.epochs_done,
            state.best_val_loss,
            state.best_epoch,
        )
        return state
    if resume:
        log.info("%s: no saved state at %s, starting from epoch 1", settings.name, state_path)
    return TrainingState(stage=settings.name, options=options)


def evaluate_loss(
    network: nn.Module, loss_fn: LossFunction, source: BatchSource, batch_size: int, device: torch.device
) -> float:
    """Mean loss per item over the whole source, in eval mode (no dropout, BatchNorm running stats)."""
    was_training = network.training
    network.eval()
    total, count = 0.0, 0
    with torch.no_grad():
        for start in range(0, len(source), batch_size):
            indices = torch.arange(start, min(start + batch_size, len(source)))
            loss = loss_fn(network, source.batch(indices, device), False)
            total += float(loss) * len(indices)
            count += len(indices)
    network.train(was_training)
    return total / max(count, 1)


def train_one_epoch(
    wrapped: nn.Module,
    optimizer: torch.optim.Optimizer,
    loss_fn: LossFunction,
    source: BatchSource,
    settings: StageSettings,
    epoch: int,
    context: DistributedContext,
    progress: bool = True,
) -> float:
    """One pass over `source` in the seeded order of `epoch`; returns the mean training loss."""
    generator = torch.Generator().manual_seed(_epoch_seed(settings.seed, epoch))
    order = torch.randperm(len(source), generator=generator)  # identical on every rank
    torch.manual_seed(_epoch_seed(settings.seed, epoch, context.rank))  # noise and dropout
    n_batches = math.ceil(len(source) / settings.batch_size)
    wrapped.train()
    total, count = 0.0, 0
    # Counted in frames (a chunk item is `chunk_frames` of them), so the bar shows frames/s and
    # the time left in the epoch whatever the batch layout.
    frames_per_item = int(getattr(source, "chunk_frames", 1))
    bar = tqdm(
        total=len(source) * frames_per_item,
        desc=f"{settings.name} epoch {epoch}",
        unit="frame",
        unit_scale=True,
        leave=False,
        disable=not (progress and context.is_main),
    )
    for step in range(n_batches):
        global_batch = order[step * settings.batch_size : (step + 1) * settings.batch_size]
        if len(global_batch) < context.world_size:
            continue  # a rank with no items would stall the others in DDP's gradient all-reduce
        indices = rank_share(global_batch, context)
        loss = loss_fn(wrapped, source.batch(indices, context.device), True)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        total += float(loss.detach()) * len(indices)
        count += len(indices)
        bar.update(len(global_batch) * frames_per_item)
        bar.set_postfix(loss=f"{total / max(count, 1):.5f}")
    bar.close()
    return context.mean_over_ranks(total, count)


def fit_stage(
    stage: str,
    options: StageOptions,
    network: nn.Module,
    loss_fn: LossFunction,
    sources: tuple[BatchSource, BatchSource],
    resume: bool,
    extra_options: dict[str, Any],
) -> TrainingState:
    """`fit` of a stage that is a run of its own: its settings from its options
    (`StageSettings.of`), a distributed context of its own, its state beside `options.output`;
    `sources` are (training, validation)."""
    context = setup_distributed(options.device)
    try:
        return fit(
            network,
            loss_fn,
            *sources,
            StageSettings.of(stage, options),
            context,
            state_path_for(options.output, stage),
            resume,
            extra_options,
            options.progress and context.is_main,
        )
    finally:
        shutdown_distributed(context)


def fit(
    network: nn.Module,
    loss_fn: LossFunction,
    train_source: BatchSource,
    val_source: BatchSource,
    settings: StageSettings,
    context: DistributedContext,
    state_path: Path | None = None,
    resume: bool = False,
    extra_options: dict[str, Any] | None = None,
    progress: bool = True,
) -> TrainingState:
    """Train `network` in place for up to `settings.epochs` epochs; the best weights end up loaded.

    After every epoch rank 0 saves the state atomically to `state_path` (when given), so a kill
    loses at most the epoch in progress and `resume=True` continues from there. `extra_options`
    (e.g. a dataset fingerprint) must match on resume too.
    """
    options = {**settings.options(), **(extra_options or {})}
    state = _start_or_resume(settings, options, state_path, resume)
    network.to(context.device)
    optimizer = torch.optim.Adam(network.parameters(), lr=settings.learning_rate)
    if state.model_state:
        network.load_state_dict(state.model_state)
        optimizer.load_state_dict(state.optimizer_state)
    wrapped = wrap_for_training(network, context)
    while not state.finished and state.epochs_done < settings.epochs:
        epoch = state.epochs_done + 1
        started = time.perf_counter()
        train_loss = train_one_epoch(wrapped, optimizer, loss_fn, train_source, settings, epoch, context, progress)
        context.sync_buffers(network)
        val_loss = evaluate_loss(
            network, loss_fn, val_source, settings.eval_batch_size or settings.batch_size, context.device
        )
        if not math.isfinite(train_loss):
            raise GestureRobotError(
                f"{settings.name} epoch {epoch}: the training loss became {train_loss}; "
                "lower --learning-rate or check the dataset for extreme values"
            )
        record = EpochRecord(
            epoch=epoch, train_loss=train_loss, val_loss=val_loss, seconds=time.perf_counter() - started
        )
        _update_state(state, network, optimizer, record, settings)
        if context.is_main:
            line = (
                f"{settings.name} epoch {epoch}/{settings.epochs}: train loss {train_loss:.6f}, "
                f"validation loss {val_loss:.6f}{' (best)' if state.best_epoch == epoch else ''}, "
                f"{record.seconds:.1f} s"
            )
            tqdm.write(line) if progress else log.info(line)
            if state.finished:
                log.info(
                    "%s: stopping early after epoch %d, validation loss %.6g (best %.6g at epoch %d)",
                    settings.name,
                    epoch,
                    val_loss,
                    state.best_val_loss,
                    state.best_epoch,
                )
            if state_path is not None:
                save_state(state, state_path)
        context.barrier()
    if not state.finished:
        state.finished = True
        if context.is_main and state_path is not None:
            save_state(state, state_path)
        context.barrier()
    if state.best_state:
        network.load_state_dict(state.best_state)
    return state


def _update_state(
    state: TrainingState,
    network: nn.Module,
    optimizer: torch.optim.Optimizer,
    record: EpochRecord,
    settings: StageSettings,
) -> None:
    state.epochs_done = record.epoch
    state.history.append(record)
    state.model_state = _cpu_copy(network.state_dict())
    state.optimizer_state = copy.deepcopy(optimizer.state_dict())
    if (
        settings.stop_above_best is not None
        and math.isfinite(state.best_val_loss)
        and record.val_loss > state.best_val_loss * (1.0 + settings.stop_above_best)
    ):
        state.epochs_without_improvement += 1
        state.finished = True
    elif math.isfinite(record.val_loss) and record.val_loss < state.best_val_loss - settings.min_delta:
        state.best_val_loss = record.val_loss
        state.best_epoch = record.epoch
        state.best_state = _cpu_copy(network.state_dict())
        state.epochs_without_improvement = 0
    else:
        state.epochs_without_improvement += 1
        state.finished = settings.patience is not None and state.epochs_without_improvement >= settings.patience


def _cpu_copy(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {name: tensor.detach().to("cpu", copy=True) for name, tensor in tensors.items()}

"""One training stage: seeded epochs, early stopping on validation loss, atomic resumable state.

The loop knows nothing about speech or motion. A stage gives it a network, a loss and two
`BatchSource`s; it returns the `TrainingState` whose `best_state` holds the weights with the
lowest validation loss (already loaded into the network when `fit` returns).
"""

from __future__ import annotations

import copy
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Protocol

import torch
from torch import nn
from tqdm import tqdm

from gesture_robot.errors import GestureRobotError
from gesture_robot.model.ddp import DistributedContext, rank_share, wrap_for_training
from gesture_robot.model.training_state import (
    EpochRecord,
    TrainingState,
    check_same_options,
    load_state,
    save_state,
)

log = logging.getLogger(__name__)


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
    min_delta: float = 0.0      # an improvement must beat the best by more than this
    eval_batch_size: int = 0    # items per validation batch; 0 = batch_size (memory stays the same)
    stop_above_best: float | None = None

    def options(self) -> dict[str, Any]:
        options = {"stage": self.name, "batch_size": self.batch_size, "learning_rate": self.learning_rate,
                   "patience": self.patience, "seed": self.seed, "min_delta": self.min_delta}
        if self.stop_above_best is not None:
            options["stop_above_best"] = self.stop_above_best
        return options


def _epoch_seed(seed: int, epoch: int, rank: int = 0) -> int:
    # Distinct, reproducible streams per (seed, epoch, rank) so a resumed epoch repeats exactly.
    return (seed * 1_000_003 + epoch * 7_919 + rank * 104_729) % (2 ** 63)


def _start_or_resume(settings: StageSettings, options: dict[str, Any], state_path: Path | None,
                     resume: bool) -> TrainingState:
    if resume and state_path is not None and state_path.exists():
        state = load_state(state_path)
        check_same_options(state, options, state_path)
        log.info("%s: resuming after epoch %d (best validation loss %.6g at epoch %d)", settings.name,
                 state.epochs_done, state.best_val_loss, state.best_epoch)
        return state
    if resume:
        log.info("%s: no saved state at %s, starting from epoch 1", settings.name, state_path)
    return TrainingState(stage=settings.name, options=options)


def evaluate_loss(network: nn.Module, loss_fn: LossFunction, source: BatchSource, batch_size: int,
                  device: torch.device) -> float:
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


def train_one_epoch(wrapped: nn.Module, optimizer: torch.optim.Optimizer, loss_fn: LossFunction,
                     source: BatchSource, settings: StageSettings, epoch: int,
                     context: DistributedContext, progress: bool = True) -> float:
    """One pass over `source` in the seeded order of `epoch`; returns the mean training loss."""
    generator = torch.Generator().manual_seed(_epoch_seed(settings.seed, epoch))
    order = torch.randperm(len(source), generator=generator)   # identical on every rank
    torch.manual_seed(_epoch_seed(settings.seed, epoch, context.rank))  # noise and dropout
    n_batches = math.ceil(len(source) / settings.batch_size)
    wrapped.train()
    total, count = 0.0, 0
    bar = tqdm(range(n_batches), desc=f"{settings.name} epoch {epoch}", unit="batch", leave=False,
               disable=not (progress and context.is_main))
    for step in bar:
        global_batch = order[step * settings.batch_size:(step + 1) * settings.batch_size]
        if len(global_batch) < context.world_size:
            continue  # a rank with no items would stall the others in DDP's gradient all-reduce
        indices = rank_share(global_batch, context)
        loss = loss_fn(wrapped, source.batch(indices, context.device), True)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        total += float(loss.detach()) * len(indices)
        count += len(indices)
        bar.set_postfix(loss=f"{total / max(count, 1):.5f}")
    bar.close()
    return context.mean_over_ranks(total, count)


def fit(network: nn.Module, loss_fn: LossFunction, train_source: BatchSource, val_source: BatchSource,
        settings: StageSettings, context: DistributedContext, state_path: Path | None = None,
        resume: bool = False, extra_options: dict[str, Any] | None = None, progress: bool = True) -> TrainingState:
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
        train_loss = train_one_epoch(wrapped, optimizer, loss_fn, train_source, settings, epoch, context,
                                     progress)
        context.sync_buffers(network)
        val_loss = evaluate_loss(network, loss_fn, val_source, settings.eval_batch_size or settings.batch_size,
                                 context.device)
        if not math.isfinite(train_loss):
            raise GestureRobotError(f"{settings.name} epoch {epoch}: the training loss became {train_loss}; "
                                    "lower --learning-rate or check the dataset for extreme values")
        record = EpochRecord(epoch=epoch, train_loss=train_loss, val_loss=val_loss,
                             seconds=time.perf_counter() - started)
        _update_state(state, network, optimizer, record, settings)
        if context.is_main:
            line = (f"{settings.name} epoch {epoch}/{settings.epochs}: train loss {train_loss:.6f}, "
                    f"validation loss {val_loss:.6f}{' (best)' if state.best_epoch == epoch else ''}, "
                    f"{record.seconds:.1f} s")
            tqdm.write(line) if progress else log.info(line)
            if state.finished:
                log.info("%s: stopping early after epoch %d, validation loss %.6g (best %.6g at epoch %d)",
                         settings.name, epoch, val_loss, state.best_val_loss, state.best_epoch)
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


def _update_state(state: TrainingState, network: nn.Module, optimizer: torch.optim.Optimizer,
                  record: EpochRecord, settings: StageSettings) -> None:
    state.epochs_done = record.epoch
    state.history.append(record)
    state.model_state = _cpu_copy(network.state_dict())
    state.optimizer_state = copy.deepcopy(optimizer.state_dict())
    if (settings.stop_above_best is not None and math.isfinite(state.best_val_loss)
            and record.val_loss > state.best_val_loss * (1.0 + settings.stop_above_best)):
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

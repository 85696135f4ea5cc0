"""Several processes, GPUs or machines through `torchrun` (PyTorch DistributedDataParallel).

`gesture-robot train` runs as one process by default. Started by `torchrun` (which sets RANK,
WORLD_SIZE, LOCAL_RANK, MASTER_ADDR and MASTER_PORT) it joins a process group instead: gloo on
CPUs, NCCL on GPUs. Every rank holds the same network (DDP averages the gradients), takes its
share of each global batch, computes the same validation loss and so takes the same
early-stopping decisions; only rank 0 writes files.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn

from gesture_robot.errors import GestureRobotError

log = logging.getLogger(__name__)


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
    return global_batch[context.rank::context.world_size]

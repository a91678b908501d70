"""Data-parallel training with torch.distributed: the process group torchrun describes, shards and gathers.

There is no launcher here: `torchrun --nproc-per-node N -m cli.app train ...` sets RANK/WORLD_SIZE and we join.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistContext:
    rank: int = 0
    world_size: int = 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    def shard(self, global_batch: torch.Tensor) -> torch.Tensor:
        """This rank's contiguous slice of a global batch (its size must divide by the world size)."""
        if global_batch.shape[0] % self.world_size:
            raise ValueError(f"global batch {global_batch.shape[0]} does not divide by world size {self.world_size}")
        per = global_batch.shape[0] // self.world_size
        return global_batch[self.rank * per : (self.rank + 1) * per]

    def mean(self, value: torch.Tensor) -> float:
        """A scalar averaged over ranks (for logging the global loss)."""
        if not self.enabled:
            return float(value.detach())
        out = value.detach().clone().reshape(1)
        dist.all_reduce(out)
        return float(out) / self.world_size

    def barrier(self) -> None:
        if self.enabled:
            dist.barrier()


def init_distributed() -> DistContext:
    """Join the process group torchrun set up (gloo on CPU), or run alone when not launched by torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistContext()
    if not dist.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        dist.init_process_group(backend=backend)
    local_world = int(os.environ.get("LOCAL_WORLD_SIZE", str(world)))
    torch.set_num_threads(max(1, (os.cpu_count() or 1) // local_world))
    return DistContext(rank=dist.get_rank(), world_size=dist.get_world_size())


def shutdown_distributed(ctx: DistContext) -> None:
    if ctx.enabled and dist.is_initialized():
        dist.destroy_process_group()


class _GatherWithGrad(torch.autograd.Function):
    """all_gather whose backward sums every rank's gradient and keeps this rank's slice.

    torch.distributed.nn.all_gather does the same through all_to_all; this uses only all_reduce, which every backend
    (gloo on the CPU included) supports.
    """

    @staticmethod
    def forward(ctx, tensor: torch.Tensor) -> torch.Tensor:
        world = dist.get_world_size()
        parts = [torch.empty_like(tensor) for _ in range(world)]
        dist.all_gather(parts, tensor.contiguous())
        ctx.rank, ctx.rows = dist.get_rank(), tensor.shape[0]
        return torch.cat(parts)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        grad = grad.contiguous().clone()
        dist.all_reduce(grad)
        return grad[ctx.rank * ctx.rows : (ctx.rank + 1) * ctx.rows]


def gather_rows(ctx: DistContext, tensor: torch.Tensor, with_grad: bool = True) -> torch.Tensor:
    """Every rank's rows concatenated in rank order (identity when running alone)."""
    if not ctx.enabled:
        return tensor
    if with_grad:
        return _GatherWithGrad.apply(tensor)
    parts = [torch.empty_like(tensor) for _ in range(ctx.world_size)]
    dist.all_gather(parts, tensor.contiguous())
    return torch.cat(parts)

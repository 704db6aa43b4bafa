"""Process-group setup for ``torchrun``: one process per device, rank 0 writes.

Under ``torchrun --nproc-per-node N`` (or any launcher that sets ``RANK``,
``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR``/``MASTER_PORT``) the process
joins the default group: NCCL on CUDA, gloo on CPU. Without those variables it
is a single process of world size 1 and nothing is initialised.

>>> env = DistEnv(rank=0, world=1, local_rank=0, device="cpu")
>>> env.is_main, env.distributed
(True, False)
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from hltp.errors import UserError


@dataclass(frozen=True)
class DistEnv:
    rank: int
    world: int
    local_rank: int
    device: str

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world > 1


def resolve_device(requested: str | None, local_rank: int = 0) -> str:
    """``"cpu"`` (also for None, ``--device``'s default), or ``"cuda:<local_rank>"`` when CUDA
    is asked for and available."""
    if requested is None or requested == "cpu":
        return "cpu"
    if requested.startswith("cuda"):
        if not torch.cuda.is_available():
            raise UserError("--device cuda was asked for, but CUDA is not available here")
        return f"cuda:{local_rank}" if requested == "cuda" else requested
    raise UserError(f"unknown device {requested!r}; use cpu or cuda")


def init_distributed(requested_device: str = "cpu") -> DistEnv:
    """Join the process group described by the launcher's environment, if any."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = resolve_device(requested_device, local_rank)
    if world > 1:
        import torch.distributed as dist

        if not dist.is_initialized():
            backend = "nccl" if device.startswith("cuda") else "gloo"
            if device.startswith("cuda"):
                torch.cuda.set_device(device)
            dist.init_process_group(backend=backend)
    return DistEnv(rank=rank, world=world, local_rank=local_rank, device=device)


def barrier(env: DistEnv) -> None:
    if env.distributed:
        import torch.distributed as dist

        dist.barrier()


def shutdown(env: DistEnv, clean: bool = True) -> None:
    """Leave the process group.

    After a ``clean`` run the ranks first meet at a barrier, so that none tears
    its gloo connections down, and exits, while another still works (rank 0
    writes the last checkpoint after the others are done); a rank leaving alone
    can abort in gloo's teardown. After a failure there is no barrier: the other
    ranks may never reach it.
    """
    if env.distributed:
        import torch.distributed as dist

        if dist.is_initialized():
            if clean:
                dist.barrier()
            dist.destroy_process_group()

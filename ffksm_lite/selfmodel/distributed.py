"""Training in many processes: started by ``torchrun`` (``WORLD_SIZE`` > 1 in the environment),
:func:`~ffksm_lite.selfmodel.train.train` joins the process group (NCCL on GPUs, gloo on CPUs) and
wraps the renderer in :class:`~torch.nn.parallel.DistributedDataParallel`. Every process draws the
same global batch from the same seed and renders its own slice of the images (:meth:`Dist.share`);
DDP averages the gradients, so the run follows the one-process run up to floating-point summation
order (``tests/test_distributed.py``: two gloo processes against one, float32). Rank 0 alone
evaluates and writes files; :func:`agree` makes every process stop after the same step.

Explained in chapter 3 (``notebooks/03_self_model``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
from torch import nn

from ffksm_lite.selfmodel.view import SelfModel

__all__ = ["Dist", "choose_device", "join_process_group", "BatchRenderer", "agree"]


def choose_device(name: str = "auto") -> torch.device:
    """``cpu``, ``cuda``, ``cuda:N``, or ``auto``: CUDA when present; a CUDA device this machine
    lacks is refused in one line (before a training writes anything)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda" and (not torch.cuda.is_available() or (device.index or 0) >= torch.cuda.device_count()):
        have = f"{torch.cuda.device_count()} CUDA devices" if torch.cuda.is_available() else "no CUDA device"
        raise ValueError(f"--device {name}: this machine has {have}; use --device cpu (or auto)")
    return device


@dataclass(frozen=True)
class Dist:
    """This process's place in a torchrun job (rank 0 of 1 when run alone)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0

    def share(self, n: int) -> slice:
        """This rank's slice of ``n`` items (``n`` must divide evenly)."""
        if n % self.world:
            raise ValueError(f"images_per_batch={n} does not divide among {self.world} processes")
        k = n // self.world
        return slice(self.rank * k, (self.rank + 1) * k)


def join_process_group(device_name: str) -> tuple[Dist, torch.device]:
    """This process's place in the job and its device, joining torchrun's process group if it is one."""
    import torch.distributed as dist

    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Dist(), choose_device(device_name)
    if "RANK" not in os.environ:
        raise ValueError(
            f"WORLD_SIZE={world} is set but RANK is not: start a training in several processes with torchrun "
            "(torchrun --nproc_per_node=N -m ffksm_lite train ...), or unset WORLD_SIZE"
        )
    d = Dist(int(os.environ["RANK"]), world, int(os.environ.get("LOCAL_RANK", "0")))
    device = choose_device(device_name)
    if device.type == "cuda":
        device = torch.device("cuda", d.local_rank)
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return d, device


class BatchRenderer(nn.Module):
    """``SelfModel.render_rays`` as a module, so that DistributedDataParallel can wrap it."""

    def __init__(self, sm: SelfModel):
        super().__init__()
        self.model = sm.model
        self._sm = (sm,)  # not a submodule: its parameters are self.model's

    def forward(self, angles_rad, pixel_index, n_samples: int, jitter):
        return self._sm[0].render_rays(angles_rad, pixel_index, n_samples, jitter)


def agree(flag: bool, dist: Dist, device: torch.device) -> bool:
    """Whether any process of the job has ``flag`` set (the flag itself when alone), so that every
    process stops after the same step."""
    if dist.world <= 1:
        return flag
    import torch.distributed as tdist

    t = torch.tensor([1.0 if flag else 0.0], device=device)
    tdist.all_reduce(t, op=tdist.ReduceOp.MAX)
    return bool(t.item())

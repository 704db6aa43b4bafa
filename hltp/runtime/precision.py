"""``--precision fp32|bf16``: the arithmetic of training and evaluation forwards.

``fp32`` (the default) runs everything in float32. ``bf16`` runs the forward
pass under ``torch.autocast`` in bfloat16 (matrix products and convolutions in
bf16, reductions, softmax and the losses in float32 where autocast keeps them
there); parameters, gradients and optimizer state stay float32. It pays on
GPUs and on CPUs with bf16 matrix units (AMX, AVX512-BF16); on a CPU without
them it is slower than fp32. ``benchmarks/model_speed.py --precision fp32
bf16`` measures both on the machine at hand.

>>> with autocast("cpu", "fp32"):
...     pass
>>> check_precision("fp16")
Traceback (most recent call last):
...
hltp.errors.UserError: unknown precision 'fp16'; use fp32 or bf16
"""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING, ContextManager

from hltp.errors import UserError

if TYPE_CHECKING:
    import torch

PRECISIONS = ("fp32", "bf16")


def check_precision(precision: str) -> str:
    if precision not in PRECISIONS:
        raise UserError(f"unknown precision {precision!r}; use {' or '.join(PRECISIONS)}")
    return precision


def autocast(device: str | torch.device, precision: str) -> ContextManager:
    """The context a forward pass on ``device`` runs in at ``precision``."""
    if check_precision(precision) == "fp32":
        return contextlib.nullcontext()
    import torch  # here, not at the top: hltp train/eval --help read PRECISIONS without torch

    return torch.autocast(device_type=torch.device(device).type, dtype=torch.bfloat16)

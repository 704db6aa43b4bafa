"""``--precision fp32|bf16``: the arithmetic of training and evaluation forwards.

``fp32`` (the default) runs everything in float32. ``bf16`` runs the forward
pass under ``torch.autocast`` in bfloat16 (matrix products and convolutions in
bf16, reductions, softmax and the losses in float32 where autocast keeps them
there); parameters, gradients and optimizer state stay float32. It pays on
GPUs and on CPUs with bf16 matrix units (AMX, AVX512-BF16); on a CPU without
them it is several times slower than fp32 (docs/performance.md), so
:func:`check_precision` refuses bf16 for a CPU without native bf16 kernels, in
one line that names the CPU capability and the alternative.
``benchmarks/model_speed.py --precision fp32 bf16`` measures both on the
machine at hand.

Under CPU autocast on such a CPU the recurrent layers run in float32
(:func:`run_recurrent`): oneDNN has no bf16 LSTM/GRU kernel there, so the
models still run under :func:`autocast` on any CPU (library use, benchmarks).

>>> with autocast("cpu", "fp32"):
...     pass
>>> check_precision("fp16")
Traceback (most recent call last):
...
hltp.errors.UserError: unknown precision 'fp16'; use fp32 or bf16
"""

from __future__ import annotations

import contextlib
import functools
from typing import TYPE_CHECKING, ContextManager

from hltp.errors import UserError

if TYPE_CHECKING:
    import torch
    from torch import Tensor, nn

PRECISIONS = ("fp32", "bf16")


@functools.cache
def cpu_has_native_bf16() -> bool:
    """Whether this CPU's oneDNN has bf16 kernels (AVX512-BF16, AMX, AVX2-VNNI-2).

    oneDNN's own answer, so ``ONEDNN_MAX_CPU_ISA=AVX2`` makes an AMX machine say no.
    """
    import torch

    return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


def check_precision(precision: str, device: str | torch.device | None = None) -> str:
    """``precision`` if it is known and, on a CPU ``device``, pays there; else :class:`UserError`."""
    if precision not in PRECISIONS:
        raise UserError(f"unknown precision {precision!r}; use {' or '.join(PRECISIONS)}")
    if precision == "bf16" and device is not None and str(device).startswith("cpu") \
            and not cpu_has_native_bf16():
        import torch

        raise UserError(f"--precision bf16: this CPU has no native bf16 kernels (torch CPU capability "
                        f"{torch.backends.cpu.get_cpu_capability()}, no AVX512-BF16 or AMX), where bf16 "
                        f"runs several times slower than fp32; use --precision fp32, or --device cuda")
    return precision


def autocast(device: str | torch.device, precision: str) -> ContextManager:
    """The context a forward pass on ``device`` runs in at ``precision``."""
    if check_precision(precision) == "fp32":
        return contextlib.nullcontext()
    import torch  # here, not at the top: hltp train/eval --help read PRECISIONS without torch

    return torch.autocast(device_type=torch.device(device).type, dtype=torch.bfloat16)


def run_recurrent(rnn: nn.RNNBase, x: Tensor) -> tuple[Tensor, object]:
    """``rnn(x)``; in float32 under CPU bf16 autocast when the CPU has no native bf16.

    There torch sends a float32 input to oneDNN's bf16 LSTM, which does not exist
    ("could not create a primitive descriptor"), and a bf16 input to an emulated kernel
    slower than float32's. The outputs are float32; the layers after them cast as autocast does.
    """
    import torch

    if x.device.type == "cpu" and torch.is_autocast_enabled("cpu") \
            and torch.get_autocast_dtype("cpu") == torch.bfloat16 and not cpu_has_native_bf16():
        with torch.autocast("cpu", enabled=False):
            return rnn(x.float())
    return rnn(x)

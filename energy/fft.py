"""What an FFT costs in real arithmetic, and how to recognise fasnn's DFT basis in a matmul.

Pure functions used by the operation counter (:mod:`hltp_energy.counts`): an FFT is priced as
radix-2 butterflies, and a matmul against fasnn's stacked DFT basis is counted as the FFT it is.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


def fft_op_counts(n: int, real_input: bool) -> tuple[int, int]:
    """(real multiplies, real additions) of one length-``n`` FFT.

    Radix-2 Cooley-Tukey: ``n/2 log2 n`` butterflies, each one complex multiply
    (4 real multiplies, 2 additions) and two complex additions (4 additions),
    so ``2 n log2 n`` multiplies and ``3 n log2 n`` additions; a real input
    costs half (the packed half-length transform). ``log2 n`` is rounded up for
    lengths that are not powers of two, an estimate.

    >>> fft_op_counts(8, real_input=False)
    (48, 72)
    >>> fft_op_counts(8, real_input=True)
    (24, 36)
    >>> fft_op_counts(1, real_input=True)
    (0, 0)
    """
    if n <= 1:
        return 0, 0
    stages = math.ceil(math.log2(n))
    mults, adds = 2 * n * stages, 3 * n * stages
    if real_input:
        return mults // 2, adds // 2
    return mults, adds


def is_dft_basis(t: Tensor) -> bool:
    """True when ``t`` (2K, T) is ``fasnn``'s real DFT basis of a T-step window, stacked."""
    if not isinstance(t, Tensor) or t.dim() != 2 or t.shape[0] != 2 * (t.shape[1] // 2 + 1):
        return False
    try:
        from fasnn.fourier import dft_basis
    except ImportError:
        return False
    ref = dft_basis(t.shape[1], dtype=t.dtype, device=t.device).reshape(t.shape)
    return bool(torch.equal(t, ref))

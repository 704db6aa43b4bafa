"""Fourier features over the time axis of the pre-firing voltage.

Shape legend: T steps, B batch, H neurons, K = T // 2 + 1 one-sided frequencies.

The DFT of the pre-firing voltage ``V_pre`` along time (Liao et al., "Student
Model") is ``X_k = sum_t V_pre(t) * exp(-2 pi i k t / T)`` for ``k = 0 .. T // 2``
(one-sided, as ``torch.fft.rfft``; shape (T // 2 + 1, B, H)). Two spectra are offered:

* ``"paper"``: ``W = (|Re X| + |Im X|)^2``, the paper's power spectrum;
* ``"power"``: ``|X|^2 = Re X^2 + Im X^2``, the standard power spectrum.

:func:`voltage_spectrum` takes a whole sequence; :func:`dft_step` keeps running
DFT sums in a :class:`DFTState` for a known window length ``T``, so a stream of
single steps gives the same spectrum after ``T`` steps from :func:`dft_init`.

>>> import torch
>>> v = torch.tensor([1.0, 0.0, -1.0, 0.0]).view(4, 1, 1)  # one cycle per window
>>> voltage_spectrum(v, "power").flatten().tolist()
[0.0, 4.0, 0.0]
>>> state = dft_init(4, batch_size=1, hidden=1)
>>> for t in range(4):
...     state = dft_step(v[t], state, window=4)
>>> [round(x, 4) for x in dft_spectrum(state, "power").flatten().tolist()]
[0.0, 4.0, 0.0]
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

SPECTRA = ("paper", "power")


class DFTState(NamedTuple):
    """Running one-sided DFT sums of the voltage seen so far in the window."""

    re: Tensor  # (K, B, H)
    im: Tensor  # (K, B, H)
    step: Tensor  # (): position in the window, 0 .. T - 1 (float, exact below 2**24)


def check_spectrum(kind: str) -> str:
    """Return ``kind`` if it names a spectrum in :data:`SPECTRA`, else raise ``ValueError``."""
    if kind not in SPECTRA:
        raise ValueError(f"spectrum must be one of {SPECTRA}, got {kind!r}")
    return kind


def spectrum_from_parts(parts: Tensor, kind: str = "paper") -> Tensor:
    """The spectrum named ``kind`` from ``parts`` (2, ...): real and imaginary parts stacked."""
    if kind == "paper":
        return parts.abs().sum(dim=0).square()
    if kind == "power":
        return parts.square().sum(dim=0)
    raise ValueError(f"spectrum must be one of {SPECTRA}, got {kind!r}")


def dft_basis(steps: int, *, device=None, dtype=None) -> Tensor:
    """Real DFT basis (2, K, T): ``cos`` and ``-sin`` of ``2 pi k t / steps``.

    ``basis[0] @ v`` is the real part, ``basis[1] @ v`` the imaginary part of the
    DFT of ``v`` (T, ...). ``k t`` is reduced modulo ``steps`` first, which keeps
    the angle exact for long windows.
    """
    k = torch.arange(steps // 2 + 1, device=device, dtype=dtype).view(-1, 1)  # (K, 1)
    t = torch.arange(steps, device=device, dtype=dtype).view(1, -1)  # (1, T)
    angle = (2.0 * math.pi / steps) * torch.remainder(k * t, steps)  # (K, T)
    return torch.stack([torch.cos(angle), -torch.sin(angle)])  # (2, K, T)


def voltage_spectrum(v_pre: Tensor, kind: str = "paper") -> Tensor:
    """Spectrum of ``v_pre`` (T, B, H) along time: (T // 2 + 1, B, H).

    The one-sided DFT equals ``torch.fft.rfft(v_pre, dim=0)``; it is computed as
    one real matrix product, which on CPU is several times faster than ``rfft``
    with its complex backward for the short windows a spiking layer sees.
    """
    steps, batch, hidden = v_pre.shape
    basis = dft_basis(steps, device=v_pre.device, dtype=v_pre.dtype)  # (2, K, T)
    flat = v_pre.reshape(steps, batch * hidden)  # (T, B * H)
    parts = (basis.reshape(-1, steps) @ flat).view(2, -1, batch, hidden)  # (2, K, B, H)
    return spectrum_from_parts(parts, kind)


def dft_init(
    window: int,
    batch_size: int,
    hidden: int,
    *,
    device: torch.device | None = None,
    dtype: torch.dtype | None = None,
) -> DFTState:
    """Empty running sums for a window of ``window`` steps."""
    if window < 1:
        raise ValueError(f"Fourier window must be at least 1 step, got {window}")
    shape = (window // 2 + 1, batch_size, hidden)  # (K, B, H)
    zeros = torch.zeros(shape, device=device, dtype=dtype)
    return DFTState(re=zeros, im=zeros.clone(), step=torch.zeros((), device=device, dtype=zeros.dtype))


def dft_step(v_pre: Tensor, state: DFTState, window: int) -> DFTState:
    """Add one step's voltage ``v_pre`` (B, H) to the running DFT sums.

    The position wraps after ``window`` steps; the sums are the window's DFT
    exactly after ``window`` steps from :func:`dft_init` (start a new state for
    the next window).
    """
    k = torch.arange(state.re.shape[0], device=v_pre.device, dtype=v_pre.dtype)  # (K,)
    angle = (2.0 * math.pi / window) * torch.remainder(k * state.step, window)  # (K,)
    cos = torch.cos(angle).view(-1, 1, 1)  # (K, 1, 1)
    sin = torch.sin(angle).view(-1, 1, 1)  # (K, 1, 1)
    return DFTState(
        re=state.re + cos * v_pre,
        im=state.im - sin * v_pre,
        step=torch.remainder(state.step + 1.0, window),
    )


def dft_spectrum(state: DFTState, kind: str = "paper") -> Tensor:
    """Spectrum (K, B, H) of the running sums in ``state``."""
    return spectrum_from_parts(torch.stack([state.re, state.im]), kind)  # parts (2, K, B, H)


def spectrum_features(spectrum: Tensor, steps: int) -> Tensor:
    """A spectrum (K, B, H) of ``steps`` steps as per-sample features (B, K * H), divided by
    ``steps**2`` (so their scale does not grow with the window), frequency-major: column
    ``k H + h`` is frequency k of neuron h."""
    return (spectrum / steps**2).permute(1, 0, 2).flatten(1)  # (B, K, H) -> (B, K * H)

"""``membrane_probe``: fasnn's explicit membrane state mirrored onto ``neuron.mem``, for hook-based tools.

fasnn's neurons keep no state on the module: it passes in and out of each
step (:mod:`fasnn.functional`), which is what makes streaming, ONNX tracing
and ``torch.compile`` simple, and it stays so by default. Tools written for
snntorch's stateful neurons read the membrane from the module instead:
NeuroBench's ``MembraneUpdates`` reads ``layer.mem`` in a forward pre-hook
(before the step) and in a forward hook (after it), and on a fasnn neuron
finds snntorch's empty placeholder, so it counts 0 updates.

Inside ``with membrane_probe(model):`` every :class:`~fasnn.AdaptiveLeaky`
and :class:`~fasnn.LeakyIntegrator` of ``model`` has ``mem`` set to the
voltage entering the step (the given state, or the rest state) before the
step, and to the voltage it leaves after it (the next state's ``v``). The
probe's hooks run before any other hook of the module (``prepend=True``), so
it works however the tool's hooks were registered; on exit the hooks are
removed and ``mem`` is what it was. Shapes: ``mem`` (B, H), as the state.

>>> import torch
>>> from fasnn import FASNN
>>> layer = FASNN(3, 4, fourier=False)
>>> seen = []
>>> _ = layer.neuron.register_forward_hook(lambda m, i, o: seen.append(tuple(m.mem.shape)))
>>> with membrane_probe(layer):
...     _ = layer(torch.randn(5, 2, 3))
>>> seen[0], len(seen), layer.neuron.mem.numel()  # the placeholder is back
((2, 4), 5, 0)
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

from torch import nn

from .neuron import AdaptiveLeaky
from .readout import LeakyIntegrator

_MISSING = object()


def _incoming(module: nn.Module, args: tuple, kwargs: dict):
    state = args[1] if len(args) > 1 else kwargs.get("state")
    return (state if state is not None else module.init_state(args[0].shape[0])).v


@contextmanager
def membrane_probe(model: nn.Module) -> Iterator[list[nn.Module]]:
    """Mirror each fasnn neuron's membrane onto its ``mem`` while open; yields the probed modules."""
    probed = [m for m in model.modules() if isinstance(m, (AdaptiveLeaky, LeakyIntegrator))]
    saved = [getattr(m, "mem", _MISSING) for m in probed]
    handles = []

    def before(module, args, kwargs):
        module.mem = _incoming(module, args, kwargs)

    def after(module, _args, output):
        module.mem = output[-1].v  # the next state: (spike, v_pre, state) or (v, state)

    for m in probed:
        handles.append(m.register_forward_pre_hook(before, with_kwargs=True, prepend=True))
        handles.append(m.register_forward_hook(after, prepend=True))
    try:
        yield probed
    finally:
        for h in handles:
            h.remove()
        for m, old in zip(probed, saved):
            if old is _MISSING:
                del m.mem
            else:
                m.mem = old

"""Where a tensor came from, during one counted forward pass: the model's constants or a spike train.

The operation counter (:mod:`hltp_energy.counts`) needs two facts about an
operand that its value alone does not give:

* whether it is a **model constant**, derived only from parameters and
  buffers (a one-hot maneuver code, a transposed weight). A product of two
  constants is the same for every sample, so a batched forward pass computes
  it once for the whole batch, while a sample run alone computes it once per
  sample. The counter charges it once per sample, so counts per sample do not
  depend on the batch size;
* which **spiking population** emitted a spike operand, so the quantized-ANN
  baseline knows over how many time steps that population's spikes are
  integrated (:mod:`hltp_energy.qann`).

Both are tracked by identity through every dispatched operation: an output
is a constant when every tensor input is one and it is no larger than the
largest of them (growing a constant to the batch's shape, as ``expand`` or
``new_zeros`` do for an initial state, makes a per-sample tensor); otherwise
it carries the population label of its first labelled input, if any. A
spiking neuron's output spikes are labelled with the neuron's module name
when the module returns (:meth:`Provenance.emit`).

>>> import torch
>>> w = torch.nn.Parameter(torch.ones(3, 2))
>>> p = Provenance([w])
>>> wt, state = w.t(), w.new_zeros(8, 3)  # as a forward pass under the counter would make them
>>> p.record((w,), wt); p.record((w,), state)
>>> p.constant_product((wt, w)), p.is_constant(state)  # an initial state grows to the batch
(True, False)
>>> spikes = torch.zeros(4, 2)
>>> p.emit("lif", spikes); p.source((spikes, wt))
'lif'
"""

from __future__ import annotations

from typing import Any, Iterable

from torch import Tensor
from torch.utils._pytree import tree_leaves
from torch.utils.weak import WeakIdKeyDictionary

CONSTANT = ""  # the label of a model constant; population labels are module names (never "")


def _tensors(tree: Any) -> list[Tensor]:
    return [t for t in tree_leaves(tree) if isinstance(t, Tensor)]


class Provenance:
    """Labels of the tensors of one forward pass: ``CONSTANT`` or a spiking module's name."""

    def __init__(self, constants: Iterable[Tensor]) -> None:
        self._labels = WeakIdKeyDictionary()
        for t in constants:
            self._labels[t] = CONSTANT

    def record(self, inputs: Any, outputs: Any) -> None:
        """Label the tensors of ``outputs`` of one operation on ``inputs`` (nested args)."""
        ins, outs = _tensors(inputs), _tensors(outputs)
        if not outs:
            return
        labels = [self._labels.get(t) for t in ins]
        largest = max((t.numel() for t in ins), default=0)
        for out in outs:
            if ins and all(label == CONSTANT for label in labels) and out.numel() <= largest:
                self._labels[out] = CONSTANT
            else:
                source = next((label for label in labels if label), None)
                if source is None:
                    self._labels.pop(out, None)  # in place on a labelled tensor: no longer what it was
                else:
                    self._labels[out] = source

    def emit(self, population: str, spikes: Tensor) -> None:
        """``spikes`` were emitted by the spiking module ``population``."""
        self._labels[spikes] = population

    def is_constant(self, t: Tensor) -> bool:
        return self._labels.get(t) == CONSTANT

    def constant_product(self, args: Any) -> bool:
        """True when every tensor in ``args`` (an operation's inputs) is a model constant."""
        ins = _tensors(args)
        return bool(ins) and all(self.is_constant(t) for t in ins)

    def source(self, args: Any) -> str:
        """The first spiking population that labels a tensor of ``args``, or ``""`` for none."""
        return next((label for t in _tensors(args) if (label := self._labels.get(t))), "")

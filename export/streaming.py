"""The student as one time step, ``(x_t, state) -> (out_t, state')``, for real-time hosts.

Shape legend: B batch, A = 40 agents, H spiking neurons, K = T // 2 + 1
frequencies of the Fourier window of T = ``hist_steps`` steps (8), T_h the
batch's history steps, M modes, T_f future steps.

A host feeds one observation per step (5 Hz) and gets the prediction of the
window seen so far. The exported graph's tensors, in order:

============  =============  ===========================================================
input         shape          meaning
============  =============  ===========================================================
visual_t      (B, A, 4)      visual vectors S of this step (``TrajBatch.visual[:, :, t]``)
weight_t      (B, A)         visual-sector weights H of this step
agent_mask    (B, A) bool    agents present (agent 0, the target, always)
v             (B, H)         membrane voltage after the last reset
dft_re        (K, B, H)      running DFT sums of the pre-firing voltage, real part
dft_im        (K, B, H)      the same, imaginary part
step          ()             position in the window, 0 .. T - 1 (float)
spike_count   (B, H)         spikes emitted so far in the window (``readout = "features"``)
readout_v     (B, E)         the spike readout's integrator voltage (``readout = "spikes"``)
prev_pos      (B, 2)         the target's position at the previous step (metres)
============  =============  ===========================================================

With ``readout = "spikes"`` each step's spikes drive the student's
``spike_readout`` synapse at once (its leaky integrator carries ``readout_v``),
as in the sequence model; the spectrum part of the encoding is taken from the
running DFT sums, as with ``features``. Any ``decoder.kind`` streams: the
decoder runs on each step's encoding (a spiking decoder unrolls its T_f
steps inside the graph, starting from rest every call).

Outputs: ``traj`` (B, M, T_f, 5), ``lat_prob`` (B, n_lat), ``lon_prob``
(B, n_lon), ``spike`` (B, H) this step's spikes, then the next state under the
input names with ``_next`` appended (``v_next``, ``dft_re_next``, ...).
``dft_re``/``dft_im``/``step`` are absent for a student without Fourier
features, ``prev_pos`` for one without ``velocity_anchor``.

With ``velocity_anchor`` the decoder adds the target's last 5 Hz
displacement to every predicted step. The step reads the target's position
from agent 0's S, ``visual_t[:, 0, :2]``, which the data pipeline makes equal to
``TrajBatch.hist[:, t]`` (:mod:`hltp.data.scene`), and carries it to the next
step in ``prev_pos``, so the drift is ``visual_t[:, 0, :2] - prev_pos``; a host
must feed S built that way (prepared data and ``synthetic_batch`` are).

The window starts from :func:`init_state` (zeros: the rest voltage 0 and empty
sums). After the T-th step, ``traj`` / ``lat_prob`` / ``lon_prob`` equal the
sequence model's prediction on those T steps, and every step's ``spike``
equals the sequence model's spikes; outputs before the T-th step describe a
partial window. Start the next window from :func:`init_state` again.

>>> import torch
>>> from hltp.models.student import Student, StudentConfig
>>> student = Student(StudentConfig(hidden=8, encoding=8, velocity_anchor=True)).eval()
>>> step = StudentStep(student)
>>> [n for n in step.input_names]
['visual_t', 'weight_t', 'agent_mask', 'v', 'dft_re', 'dft_im', 'step', 'spike_count', 'prev_pos']
>>> {k: tuple(v.shape) for k, v in init_state(student, 2).items()}["dft_re"]
(5, 2, 8)
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from fasnn.fourier import DFTState, spectrum_features
from fasnn.functional import IntegratorState, NeuronState
from fasnn.layer import FASNNState, readout_features
from hltp.errors import UserError
from hltp.models.visual_pooling import pooled_visual


def _check_streamable(student: nn.Module) -> None:
    snn = getattr(student, "snn", None)
    if snn is None:
        raise UserError("streaming export needs a spiking student (neuron = 'fasnn'); "
                        "this model has no FA-SNN layer")


def state_names(student: nn.Module) -> list[str]:
    """Names of the state tensors, in graph order."""
    _check_streamable(student)
    dft = ["dft_re", "dft_im", "step"] if student.snn.fourier else []
    readout = "readout_v" if student.cfg.readout == "spikes" else "spike_count"
    anchor = ["prev_pos"] if student.cfg.velocity_anchor else []
    return ["v", *dft, readout, *anchor]


def init_state(student: nn.Module, batch_size: int) -> dict[str, Tensor]:
    """The state at the start of a window, by name."""
    _check_streamable(student)
    state = student.snn.init_state(batch_size)
    out = {"v": state.neuron.v}
    if state.dft is not None:
        out.update(dft_re=state.dft.re, dft_im=state.dft.im, step=state.dft.step)
    if student.cfg.readout == "spikes":
        out["readout_v"] = student.spike_readout.init_state(batch_size).v
    else:
        out["spike_count"] = torch.zeros_like(state.neuron.v)
    if student.cfg.velocity_anchor:
        out["prev_pos"] = state.neuron.v.new_zeros(batch_size, 2)
    return out


class StudentStep(nn.Module):
    """One step of a :class:`hltp.models.student.Student`, state in and out as tensors."""

    def __init__(self, student: nn.Module) -> None:
        super().__init__()
        _check_streamable(student)
        self.student = student
        self.window = student.cfg.hist_steps

    @property
    def input_names(self) -> list[str]:
        return ["visual_t", "weight_t", "agent_mask", *state_names(self.student)]

    @property
    def output_names(self) -> list[str]:
        heads = ["traj", "lat_prob", "lon_prob"] if self.student.cfg.multimodal else ["traj"]
        return [*heads, "spike", *(f"{n}_next" for n in state_names(self.student))]

    def forward(self, visual_t: Tensor, weight_t: Tensor, agent_mask: Tensor, *state: Tensor):
        student, snn = self.student, self.student.snn
        named = dict(zip(state_names(student), state))
        pooled = pooled_visual(visual_t[:, :, None], weight_t[:, :, None], agent_mask,
                               use_weight=student.cfg.visual_pooling)  # (B, A, 1, 4)
        x_t = pooled.flatten(1)  # (B, A * 4), agent-major as in the sequence path
        dft = DFTState(named["dft_re"], named["dft_im"], named["step"]) if snn.fourier else None
        spike, v_pre, nxt = snn.step(x_t, FASNNState(NeuronState(named["v"]), dft))
        spec = spectrum_features(snn.spectrum(nxt), self.window) if snn.fourier else None  # (B, K * H)
        if student.cfg.readout == "spikes":
            readout_v, _ = student.spike_readout.step(spike, IntegratorState(named["readout_v"]))  # (B, E)
            enc = student.head(readout_v, spec)
            carried = readout_v.clone()  # the integrator's next state, its own output
        else:
            carried = named["spike_count"] + spike
            enc = student.head(readout_features(carried / self.window, v_pre, spec))  # (B, E)
        pos = visual_t[:, 0, :2]  # (B, 2), == hist[:, t] (agent 0's S)
        drift = pos - named["prev_pos"] if student.cfg.velocity_anchor else None  # (B, 2)
        pred = student.decoder(enc, drift=drift)
        heads = [pred.traj] if pred.lat_prob is None else [pred.traj, pred.lat_prob, pred.lon_prob]
        next_state = [nxt.neuron.v]
        if snn.fourier:
            next_state += [nxt.dft.re, nxt.dft.im, nxt.dft.step]
        next_state.append(carried)
        if student.cfg.velocity_anchor:
            next_state.append(pos.clone())  # a fresh output, not an alias of the input
        return (*heads, spike, *next_state)

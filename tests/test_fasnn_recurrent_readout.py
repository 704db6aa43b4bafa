"""RecurrentFASNN, LeakyIntegrator and LeakyReadout: values by hand, gradients, batches, ONNX."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from torch import nn

from fasnn import (IntegratorState, LeakyIntegrator, LeakyReadout, NeuronState, RecurrentFASNN, RecurrentState,
                   recurrent_step)
from single_thread import one_thread  # noqa: F401 (autouse fixture)

HALF_LIFE = math.log(2.0)  # dt with eta = 1: beta = 0.5


def hand_cell() -> RecurrentFASNN:
    """2 inputs -> 2 neurons, W = I, b = 0, R = [[0, 0], [1, 0]] (neuron 0 excites neuron 1), U0 = 1."""
    cell = RecurrentFASNN(2, 2, dt=HALF_LIFE, adaptive_threshold=False)
    with torch.no_grad():
        cell.synapse.weight.copy_(torch.eye(2))
        cell.synapse.bias.zero_()
        cell.recurrent.weight.copy_(torch.tensor([[0.0, 0.0], [1.0, 0.0]]))
    return cell


def test_golden_recurrent_trajectory() -> None:
    # By hand, V_pre = V / 2 + x + R s_prev, spike when V_pre > 1, soft reset:
    # n0: 1.2* (0.2), 0.3, 1.35* (0.35);  n1: 0.3, 0.15 + 0.3 + 1 (n0's spike) = 1.45* (0.45), 0.525.
    cell = hand_cell()
    x = torch.tensor([[1.2, 0.3], [0.2, 0.3], [1.2, 0.3]]).unsqueeze(1)  # (T, B, F)
    out = cell(x)
    assert out.spikes[:, 0].tolist() == [[1, 0], [0, 1], [1, 0]]
    torch.testing.assert_close(out.voltage[:, 0], torch.tensor([[1.2, 0.3], [0.3, 1.45], [1.35, 0.525]]))


def test_module_step_equals_the_pure_function() -> None:
    torch.manual_seed(0)
    cell = RecurrentFASNN(3, 4, recurrent_scale=2.0)
    x = 2.0 * torch.randn(5, 2, 3)
    state, pure = cell.init_state(2), cell.init_state(2)
    for x_t in x:
        spike, v_pre, state = cell.step(x_t, state)
        s2, v2, pure = recurrent_step(cell.synapse(x_t), pure, cell.recurrent.weight, cell.neuron.params())
        assert torch.equal(spike, s2)
        torch.testing.assert_close(v_pre, v2)
        torch.testing.assert_close(state.neuron.v, pure.neuron.v)


def test_sequence_constant_input_and_steps_agree() -> None:
    torch.manual_seed(1)
    cell = RecurrentFASNN(3, 6, recurrent_scale=2.0)
    x = 3.0 * torch.randn(4, 3)  # (B, F)
    held = cell(x, steps=7)
    seq = cell(x[None].expand(7, -1, -1))
    assert torch.equal(held.spikes, seq.spikes)
    torch.testing.assert_close(held.voltage, seq.voltage)
    state = cell.init_state(4)
    for t in range(7):
        spike, v_pre, state = cell.step(x, state)
        assert torch.equal(spike, held.spikes[t])
    assert held.spikes.sum() > 0 and held.spikes.mean() < 1


def test_recurrent_gradient_is_the_analytic_surrogate() -> None:
    # Step 2 of the hand cell: V_pre(1) = V(0) / 2 + x + R s(0); d spike_1 / d R_10 = G(V_pre_1) * s_0(0),
    # with G = s / w_a exp(-|V - U0| / w_a), w_a = U0 w_g = 0.5.
    cell = hand_cell()
    x = torch.tensor([[1.2, 0.3], [0.2, 0.3]]).unsqueeze(1)
    out = cell(x)
    out.spikes[1, 0, 1].backward()
    v = out.voltage[1, 0, 1].item()  # 1.45
    g = 1.0 / 0.5 * math.exp(-abs(v - 1.0) / 0.5)
    assert cell.recurrent.weight.grad[1, 0].item() == pytest.approx(g, rel=1e-6)
    assert cell.recurrent.weight.grad[1, 1].item() == 0.0  # neuron 1 did not spike at step 0


def test_batched_equals_each_alone() -> None:
    torch.manual_seed(2)
    cell = RecurrentFASNN(3, 5, recurrent_scale=2.0)
    readout = LeakyReadout(5, 2, dt=HALF_LIFE)
    x = 2.0 * torch.randn(6, 3, 3)
    both = readout(cell(x).spikes)
    for b in range(3):
        torch.testing.assert_close(readout(cell(x[:, b:b + 1]).spikes), both[:, b:b + 1])


def test_wrong_shapes_and_states_are_refused() -> None:
    cell = RecurrentFASNN(3, 5)
    with pytest.raises(ValueError, match=r"\(T, B, 3\)"):
        cell(torch.zeros(2, 4, 4))
    with pytest.raises(ValueError, match="steps"):
        cell(torch.zeros(4, 3))
    with pytest.raises(ValueError, match="init_state"):
        cell.step(torch.zeros(2, 3), cell.init_state(3))
    li = LeakyIntegrator(2)
    with pytest.raises(ValueError, match="init_state"):
        li(torch.zeros(3, 2), li.init_state(2))
    with pytest.raises(ValueError, match=r"\(T, B, F\)"):
        LeakyReadout(2, 1)(torch.zeros(3, 2))


def test_integrator_golden_values_and_gradient() -> None:
    # V = V / 2 + W s + b with W = [1, 2], b = 0.5: s = (1,0), (0,0), (1,1) -> 1.5, 1.25, 4.125.
    readout = LeakyReadout(2, 1, dt=HALF_LIFE)
    with torch.no_grad():
        readout.synapse.weight.copy_(torch.tensor([[1.0, 2.0]]))
        readout.synapse.bias.fill_(0.5)
    spikes = torch.tensor([[1.0, 0.0], [0.0, 0.0], [1.0, 1.0]]).unsqueeze(1)  # (T, B, F)
    v = readout(spikes)
    torch.testing.assert_close(v[:, 0, 0], torch.tensor([1.5, 1.25, 4.125]))
    v[-1].sum().backward()
    # dV_T / dW_j = sum_t beta^(T - 1 - t) s_t[j]: (0.25 + 1, 1); dV_T / db = 0.25 + 0.5 + 1.
    torch.testing.assert_close(readout.synapse.weight.grad, torch.tensor([[1.25, 1.0]]))
    assert readout.synapse.bias.grad.item() == pytest.approx(1.75)


def test_learned_beta_stays_in_unit_interval() -> None:
    li = LeakyIntegrator(2, learn_beta=True)
    with torch.no_grad():
        li.beta.copy_(torch.tensor([1.5, -0.5]))
    v, _ = li(torch.zeros(1, 2), IntegratorState(torch.ones(1, 2)))
    assert v.tolist() == [[1.0, 0.0]]
    v.sum().backward()
    assert li.beta.grad is not None


class _CellStep(nn.Module):
    """A recurrent cell and its readout as one step with flat tensors (what an exporter takes)."""

    def __init__(self, cell: RecurrentFASNN, readout: LeakyReadout) -> None:
        super().__init__()
        self.cell, self.readout = cell, readout

    def forward(self, x, v, spike, out_v):
        s, _, state = self.cell.step(x, RecurrentState(NeuronState(v), spike))
        y, out = self.readout.step(s, IntegratorState(out_v))
        return y, state.neuron.v, state.spike, out.v


def test_step_exports_to_onnx_and_matches_onnxruntime(tmp_path: Path) -> None:
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    torch.manual_seed(3)
    step = _CellStep(RecurrentFASNN(4, 6, recurrent_scale=2.0), LeakyReadout(6, 2, dt=HALF_LIFE)).eval()
    names = ["x", "v", "spike", "out_v"]
    state = [torch.zeros(3, 6), torch.zeros(3, 6), torch.zeros(3, 2)]
    path = tmp_path / "cell.onnx"
    torch.onnx.export(step, (torch.zeros(3, 4), *state), str(path), input_names=names,
                      output_names=["y", "v_next", "spike_next", "out_v_next"], dynamo=True)
    session = ort.InferenceSession(str(path))
    onnx_state = [t.numpy() for t in state]
    fired = 0.0
    for x_t in 2.0 * torch.randn(6, 3, 4):
        with torch.no_grad():
            want = step(x_t, *state)
        got = session.run(None, dict(zip(names, [x_t.numpy(), *onnx_state])))
        assert (got[2] == want[2].numpy()).all()  # spikes equal
        for g, w in zip(got, want):
            torch.testing.assert_close(torch.from_numpy(g), w, rtol=0, atol=1e-5)
        fired += want[2].sum().item()
        state, onnx_state = list(want[1:]), got[1:]
    assert fired > 0

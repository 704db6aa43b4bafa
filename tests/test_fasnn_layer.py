"""FASNN: sequence equals a loop of steps, features, shape errors, pickling, compile, ONNX."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
import torch

from fasnn import FASNN, FlatStep
from single_thread import one_thread  # noqa: F401 (autouse fixture)

REPO = Path(__file__).resolve().parents[1]


def loop_of_steps(layer: FASNN, x: torch.Tensor):
    state = layer.init_state(x.shape[1])
    spikes, voltages = [], []
    for x_t in x:
        spike, v_pre, state = layer.step(x_t, state)
        spikes.append(spike)
        voltages.append(v_pre)
    return torch.stack(spikes), torch.stack(voltages), state


@pytest.mark.parametrize("adaptive, fourier", [(False, False), (True, False), (False, True), (True, True)])
def test_sequence_equals_loop_of_steps_with_gradients(adaptive: bool, fourier: bool) -> None:
    torch.manual_seed(0)
    layer = FASNN(3, 5, adaptive_threshold=adaptive, fourier=fourier, window=8)
    x = 2.0 * torch.randn(8, 4, 3)
    out = layer(x)
    out.voltage.square().sum().backward()
    seq_grads = [p.grad.clone() for p in layer.parameters()]
    layer.zero_grad()
    spikes, voltage, state = loop_of_steps(layer, x)
    voltage.square().sum().backward()
    assert 0 < out.spikes.sum() < out.spikes.numel()  # some, not all, neurons fire
    assert torch.equal(out.spikes, spikes)
    torch.testing.assert_close(out.voltage, voltage, rtol=0, atol=1e-6)
    for seq_grad, p in zip(seq_grads, layer.parameters()):
        torch.testing.assert_close(seq_grad, p.grad)
    if fourier:
        torch.testing.assert_close(layer.spectrum(state), out.spectrum, rtol=1e-5, atol=1e-4)
    else:
        assert out.spectrum is None and state.dft is None


def test_neuron_hooks_see_every_step_of_the_sequence_path() -> None:
    torch.manual_seed(0)
    layer = FASNN(3, 4, window=6)
    seen = []
    layer.neuron.register_forward_hook(lambda module, inputs, output: seen.append(output[1]))
    out = layer(torch.randn(6, 2, 3))
    assert len(seen) == 6
    assert torch.equal(torch.stack(seen), out.voltage)


def test_features_are_rate_last_voltage_and_scaled_spectrum() -> None:
    torch.manual_seed(0)
    layer = FASNN(2, 3, window=4)
    out = layer(torch.randn(4, 5, 2))
    features = out.features()
    assert features.shape == (5, layer.feature_size(4)) == (5, 3 * (2 + 3))
    torch.testing.assert_close(features[:, 0:3], out.spikes.mean(0))
    torch.testing.assert_close(features[:, 3:6], out.voltage[-1])
    # frequency-major: column 6 + k * 3 + h is frequency k of neuron h, divided by T^2 = 16.
    torch.testing.assert_close(features[:, 6 + 2 * 3 + 1], out.spectrum[2, :, 1] / 16)
    assert FASNN(2, 3, fourier=False)(torch.randn(4, 5, 2)).features().shape == (5, 6)


def test_wrong_shapes_name_the_expected_shape() -> None:
    layer = FASNN(4, 6, window=5)
    with pytest.raises(ValueError, match=r"expected input of shape \(T, B, 4\), got \(5, 2, 3\)"):
        layer(torch.zeros(5, 2, 3))
    with pytest.raises(ValueError, match=r"expected input of shape \(T, B, 4\), got \(5, 4\)"):
        layer(torch.zeros(5, 4))
    with pytest.raises(ValueError, match="expected 5 steps"):
        layer(torch.zeros(6, 2, 4))
    with pytest.raises(ValueError, match=r"expected a step of shape \(B, 4\), got \(2, 1, 4\)"):
        layer.step(torch.zeros(2, 1, 4), layer.init_state(2))
    with pytest.raises(ValueError, match=r"window=T"):
        FASNN(4, 6).init_state(2)
    with pytest.raises(ValueError, match="Fourier window must be at least 1"):
        FASNN(4, 6, window=0)


def test_whole_module_pickles_and_reloads() -> None:
    torch.manual_seed(0)
    layer = FASNN(3, 4, window=6)
    buffer = io.BytesIO()
    torch.save(layer, buffer)
    buffer.seek(0)
    loaded = torch.load(buffer, weights_only=False)
    x = torch.randn(6, 2, 3)
    torch.testing.assert_close(loaded(x).spectrum, layer(x).spectrum, rtol=0, atol=0)


def test_compiles_fullgraph_and_matches_eager() -> None:
    torch.manual_seed(0)
    layer = FASNN(3, 5, window=6)
    x = 2.0 * torch.randn(6, 4, 3)
    compiled = torch.compile(layer, fullgraph=True, backend="aot_eager")
    out = compiled(x)
    features = torch.compile(lambda x: layer(x).features(), fullgraph=True, backend="aot_eager")(x)
    features.sum().backward()
    grad = layer.neuron.threshold.grad.clone()
    layer.zero_grad()
    ref = layer(x)
    ref.features().sum().backward()
    assert torch.equal(out.spikes, ref.spikes)
    torch.testing.assert_close(out.spectrum, ref.spectrum)
    torch.testing.assert_close(features, ref.features())
    torch.testing.assert_close(grad, layer.neuron.threshold.grad)
    assert grad.abs().sum() > 0
    step = torch.compile(layer.step, fullgraph=True, backend="aot_eager")
    state = layer.init_state(4)
    for x_t in x:
        _, _, state = step(x_t, state)
    torch.testing.assert_close(layer.spectrum(state), ref.spectrum, rtol=1e-5, atol=1e-4)


def test_single_step_exports_to_onnx_and_matches_onnxruntime(tmp_path: Path) -> None:
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    torch.manual_seed(0)
    step = FlatStep(FASNN(4, 6, window=5)).eval()
    inputs = step.initial_inputs(torch.zeros(3, 4))
    path = tmp_path / "step.onnx"
    torch.onnx.export(step, inputs, str(path), input_names=step.input_names(),
                      output_names=step.output_names(), dynamo=True)
    session = ort.InferenceSession(str(path))
    x = 2.0 * torch.randn(5, 3, 4)
    torch_state, onnx_state = list(inputs[1:]), [t.numpy() for t in inputs[1:]]
    fired = 0.0
    for x_t in x:
        with torch.no_grad():
            expected = step(x_t, *torch_state)
        feed = dict(zip(step.input_names(), [x_t.numpy(), *onnx_state]))
        got = session.run(None, feed)
        assert (got[0] == expected[0].numpy()).all()  # spikes equal
        for g, e in zip(got[1:], expected[1:]):
            torch.testing.assert_close(torch.from_numpy(g), e, rtol=0, atol=1e-5)
        fired += expected[0].sum().item()
        torch_state, onnx_state = list(expected[2:]), got[2:]
    assert fired > 0

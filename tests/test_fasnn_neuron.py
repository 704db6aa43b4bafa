"""AdaptiveLeaky: hand-computed trajectories, threshold learning, explicit state, snntorch."""

from __future__ import annotations

import dataclasses
import math

import pytest
import snntorch
from snntorch import utils as snn_utils
import torch

from fasnn import FASNN, AdaptiveLeaky, NeuronConfig, RecurrentFASNN

HALF_LIFE = math.log(2.0)  # dt with eta = 1 gives beta = exp(-ln 2) = 0.5

# Currents I_t for neurons (a, b, c) over 5 steps, batch of 1: (T, B, H).
CURRENTS = torch.tensor([
    [0.6, 1.5, -0.4],
    [0.6, 0.0, 1.1],
    [0.6, 0.0, 0.6],
    [0.6, 1.0, 0.5],
    [0.6, 0.2, 2.5],
]).unsqueeze(1)


def run(neuron: AdaptiveLeaky, currents: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    state = neuron.init_state(currents.shape[1])
    spikes, v_pres, v_posts = [], [], []
    for current in currents:
        spike, v_pre, state = neuron(current, state)
        spikes.append(spike)
        v_pres.append(v_pre)
        v_posts.append(state.v)
    return torch.stack(spikes)[:, 0], torch.stack(v_pres)[:, 0], torch.stack(v_posts)[:, 0]


def test_golden_trajectory_fixed_threshold() -> None:
    # By hand, V_pre = V / 2 + I, spike when V_pre > 1, V = V_pre - spike:
    # a: .6, .9, 1.05*, .625, .9125;  b: 1.5*, .25, .125, 1.0625*, .23125;
    # c: -.4, .9, 1.05*, .525, 2.7625* (one soft reset leaves 1.7625).
    neuron = AdaptiveLeaky(3, adaptive_threshold=False, threshold=1.0, dt=HALF_LIFE)
    spikes, v_pre, v_post = run(neuron, CURRENTS)
    assert spikes.tolist() == [[0, 1, 0], [0, 0, 0], [1, 0, 1], [0, 1, 0], [0, 0, 1]]
    torch.testing.assert_close(v_pre, torch.tensor([
        [0.6, 1.5, -0.4],
        [0.9, 0.25, 0.9],
        [1.05, 0.125, 1.05],
        [0.625, 1.0625, 0.525],
        [0.9125, 0.23125, 2.7625],
    ]))
    torch.testing.assert_close(v_post[-1], torch.tensor([0.9125, 0.23125, 1.7625]))


def test_golden_trajectory_adaptive_per_neuron_thresholds() -> None:
    # U0 = (0.5, 1, 2). a fires every step: V_pre = .6, .65, .675, .6875, .69375;
    # b as before; c: -.4, .9, 1.05, 1.025, 3.0125* (reset to 1.0125).
    neuron = AdaptiveLeaky(3, adaptive_threshold=True, dt=HALF_LIFE)
    with torch.no_grad():
        neuron.threshold.copy_(torch.tensor([0.5, 1.0, 2.0]))
    spikes, v_pre, v_post = run(neuron, CURRENTS)
    assert spikes.tolist() == [[1, 1, 0], [1, 0, 0], [1, 0, 0], [1, 1, 0], [1, 0, 1]]
    torch.testing.assert_close(v_pre, torch.tensor([
        [0.6, 1.5, -0.4],
        [0.65, 0.25, 0.9],
        [0.675, 0.125, 1.05],
        [0.6875, 1.0625, 1.025],
        [0.69375, 0.23125, 3.0125],
    ]))
    torch.testing.assert_close(v_post[-1], torch.tensor([0.19375, 0.23125, 1.0125]))


def test_leak_goes_towards_the_rest_voltage() -> None:
    # U = 0.2, starting at rest: V_pre = (V - .2) / 2 + .2 + I -> 0.2, 1.1* (reset 0.1), 0.15.
    neuron = AdaptiveLeaky(1, dt=HALF_LIFE, rest=0.2)
    _, v_pre, v_post = run(neuron, torch.tensor([0.0, 0.9, 0.0]).view(3, 1, 1))
    torch.testing.assert_close(v_pre[:, 0], torch.tensor([0.2, 1.1, 0.15]))
    torch.testing.assert_close(v_post[:, 0], torch.tensor([0.2, 0.1, 0.15]))


def test_default_decay_is_exp_minus_one() -> None:
    assert AdaptiveLeaky(2).beta.item() == pytest.approx(math.exp(-1.0))
    assert AdaptiveLeaky(2, eta=2.0, dt=0.5).beta.item() == pytest.approx(math.exp(-0.25))


@pytest.mark.parametrize("adaptive", [True, False])
def test_threshold_moves_after_one_step_only_with_ast(adaptive: bool) -> None:
    torch.manual_seed(0)
    layer = FASNN(4, 6, adaptive_threshold=adaptive, fourier=False)
    before = layer.neuron.threshold.detach().clone()
    opt = torch.optim.SGD(layer.parameters(), lr=0.1)
    out = layer(2.0 * torch.randn(8, 5, 4))
    out.spikes.sum().backward()
    opt.step()
    moved = (layer.neuron.threshold - before).abs().max().item()
    names = [name for name, _ in layer.named_parameters()]
    if adaptive:
        assert "neuron.threshold" in names
        assert moved > 1e-3
    else:
        assert "neuron.threshold" not in names and "neuron.threshold" in dict(layer.named_buffers())
        assert moved == 0.0


def test_threshold_is_clamped_positive_in_forward() -> None:
    neuron = AdaptiveLeaky(2, min_threshold=0.05)
    with torch.no_grad():
        neuron.threshold.copy_(torch.tensor([-1.0, 0.5]))
    spike, _, state = neuron(torch.tensor([[0.1, 0.1]]))
    assert spike.tolist() == [[1.0, 0.0]]  # 0.1 > clamp(-1) = 0.05; 0.1 < 0.5
    torch.testing.assert_close(state.v, torch.tensor([[0.05, 0.1]]))


def test_removed_from_snntorch_registry_and_still_a_leaky() -> None:
    plain = snntorch.Leaky(beta=0.5)
    assert any(m is plain for m in snntorch.SpikingNeuron.instances)  # the registry is live
    neuron = AdaptiveLeaky(3)
    layer = FASNN(2, 3)
    assert isinstance(neuron, snntorch.Leaky)
    assert not any(m is neuron or m is layer.neuron for m in snntorch.SpikingNeuron.instances)


def test_no_hidden_state_between_calls() -> None:
    torch.manual_seed(0)
    layer = FASNN(3, 4, window=5)
    buffers = {k: v.clone() for k, v in layer.state_dict().items()}
    x = torch.randn(5, 2, 3)
    first = layer(x)
    snn_utils.reset(layer)  # snntorch's global reset must be a no-op for us
    second = layer(x)
    assert torch.equal(first.voltage, second.voltage) and torch.equal(first.spectrum, second.spectrum)
    assert layer.neuron.mem.numel() == 0
    assert all(torch.equal(buffers[k], v) for k, v in layer.state_dict().items())
    # A different state gives a different answer: the state really comes from the caller.
    state = layer.neuron.init_state(2)
    _, v_rest, _ = layer.neuron(torch.zeros(2, 4), state)
    _, v_high, _ = layer.neuron(torch.zeros(2, 4), state._replace(v=torch.full((2, 4), 0.5)))
    assert torch.equal(v_rest, torch.zeros(2, 4))
    torch.testing.assert_close(v_high, torch.full((2, 4), 0.5 * math.exp(-1.0)))


def test_state_of_another_batch_size_raises() -> None:
    neuron = AdaptiveLeaky(4)
    with pytest.raises(ValueError, match=r"init_state\(3\)"):
        neuron(torch.zeros(3, 4), neuron.init_state(2))
    layer = FASNN(2, 4, window=3)
    with pytest.raises(ValueError, match="batch size 2 but the input has batch size 3"):
        layer.step(torch.zeros(3, 2), layer.init_state(2))


@pytest.mark.parametrize("kwargs, message", [
    ({"threshold": 0.0}, "threshold U0 must be positive"),
    ({"threshold": -1.0}, "threshold U0 must be positive"),
    ({"w_g": 0.0}, "w_g must be positive"),
    ({"w_g": -0.5}, "w_g must be positive"),
    ({"eta": 0.0}, "eta must be positive"),
    ({"eta": -1.0}, "eta must be positive"),
    ({"dt": 0.0}, "dt must be positive"),
    ({"s": 0.0}, "scale s must be positive"),
])
def test_bad_construction_raises(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        AdaptiveLeaky(3, **kwargs)
    with pytest.raises(ValueError, match=message):
        FASNN(2, 3, **kwargs)


def test_wrong_current_shape_names_the_expected_shape() -> None:
    neuron = AdaptiveLeaky(4)
    with pytest.raises(ValueError, match=r"expected current of shape \(B, 4\), got \(2, 5\)"):
        neuron(torch.zeros(2, 5))
    with pytest.raises(ValueError, match=r"expected current of shape \(B, 4\), got \(4,\)"):
        neuron(torch.zeros(4))


def test_neuron_config_is_one_source_for_every_layer() -> None:
    cfg = NeuronConfig(threshold=0.7, eta=2.0, w_g=0.3)
    by_config = AdaptiveLeaky(3, neuron_config=cfg)
    by_keywords = AdaptiveLeaky(3, threshold=0.7, eta=2.0, w_g=0.3)
    assert by_config.neuron_config == by_keywords.neuron_config == cfg
    assert by_config.beta.item() == pytest.approx(math.exp(-0.5))
    assert by_config.spike_grad.w_g == 0.3 and torch.equal(by_config.threshold, torch.full((3,), 0.7))
    # keywords override the config's fields; the layers pass both through
    assert AdaptiveLeaky(3, neuron_config=cfg, eta=4.0).neuron_config == dataclasses.replace(cfg, eta=4.0)
    assert FASNN(2, 3, neuron_config=cfg, s=2.0).neuron.neuron_config.s == 2.0
    assert RecurrentFASNN(2, 3, neuron_config=cfg).neuron.neuron_config == cfg


def test_neuron_config_is_frozen_and_rejects_unknown_constants() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        NeuronConfig().eta = 2.0
    with pytest.raises(TypeError, match="unknown neuron constant"):
        AdaptiveLeaky(3, tau=2.0)
    with pytest.raises(ValueError, match="min_threshold must be in"):
        NeuronConfig(threshold=0.5, min_threshold=0.6)
    with pytest.raises(ValueError, match="must be a finite number"):
        NeuronConfig(eta=float("nan"))

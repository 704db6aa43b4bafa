"""NIR export of fasnn layers and the importer back: the round trip is exact."""

from __future__ import annotations

from pathlib import Path

import nir
import numpy as np
import pytest
import torch

import fasnn
from hltp.training.checkpoint import save_checkpoint
from hltp.config import to_dict
from hltp.models.decoder import DecoderConfig
from hltp.models.student import Student, StudentConfig
from hltp_export.cli import main as export_main
from hltp_export.nir import from_nir, lif_neuron_config, to_nir


def saved_run(tmp_path: Path, kind: str, cfg, model: torch.nn.Module) -> Path:
    """A run folder holding only ``model``'s checkpoint (what ``hltp-export nir`` reads)."""
    run = tmp_path / "run"
    run.mkdir()
    save_checkpoint(run / "checkpoint.pt", {"kind": kind, "config": {"model": to_dict(cfg)},
                                            "model": model.state_dict()})
    return run


@pytest.mark.parametrize("adaptive, fourier", [(True, True), (False, False), (True, False)])
def test_round_trip_through_file_gives_identical_spikes(tmp_path: Path, adaptive: bool, fourier: bool) -> None:
    torch.manual_seed(1)
    layer = fasnn.FASNN(6, 10, adaptive_threshold=adaptive, fourier=fourier, window=7 if fourier else None,
                        eta=2.5, dt=0.5, rest=0.1, bias=adaptive)
    with torch.no_grad():
        layer.neuron.threshold.copy_(0.3 + torch.rand(10))  # a different U0 per neuron
    nir.write(str(tmp_path / "l.nir"), to_nir(layer))
    back = from_nir(nir.read(str(tmp_path / "l.nir")))
    x = 2.0 * torch.randn(7, 5, 6)
    want, got = layer(x), back(x)
    assert 0.05 < want.spikes.mean().item() < 0.95  # the test exercises resets
    assert torch.equal(want.spikes, got.spikes)
    assert torch.equal(want.voltage, got.voltage)
    assert (want.spectrum is None) == (got.spectrum is None) == (not fourier)
    assert back.neuron.adaptive_threshold == adaptive
    assert (back.synapse.bias is None) == (not adaptive)
    assert back.neuron.neuron_config == layer.neuron.neuron_config  # from the node's metadata


def test_neuron_config_travels_as_metadata_and_comes_back_whole() -> None:
    cfg = fasnn.NeuronConfig(threshold=0.8, eta=3.0, dt=0.25, rest=-0.1, w_g=0.3, s=2.0, min_threshold=0.01)
    graph = to_nir(fasnn.FASNN(2, 3, fourier=False, neuron_config=cfg))
    meta = graph.nodes["neuron"].metadata
    assert {k: meta[k] for k in cfg.to_dict()} == cfg.to_dict()
    assert lif_neuron_config(graph.nodes["neuron"]) == cfg
    back = from_nir(graph)
    assert back.neuron.neuron_config == cfg
    assert (back.neuron.spike_grad.w_g, back.neuron.spike_grad.s) == (0.3, 2.0)


def test_a_foreign_lif_without_our_constants_gets_them_from_its_arrays() -> None:
    graph = to_nir(fasnn.FASNN(2, 3, fourier=False, eta=2.0, rest=0.2))
    lif = graph.nodes["neuron"]
    lif.metadata = {"reset": "subtract"}  # only the reset convention survives
    cfg = lif_neuron_config(lif)
    assert cfg.eta == pytest.approx(2.0, rel=1e-6)  # inverted from tau with dt = 1
    assert cfg.rest == pytest.approx(0.2) and cfg.w_g == fasnn.NeuronConfig().w_g


def test_lif_parameters_follow_the_euler_convention() -> None:
    layer = fasnn.FASNN(2, 3, eta=1.0, dt=1.0, fourier=False)
    lif = to_nir(layer).nodes["neuron"]
    beta = np.exp(-1.0)
    np.testing.assert_allclose(lif.tau, 1.0 / (1.0 - beta), rtol=1e-6)
    np.testing.assert_allclose(lif.r, lif.tau, rtol=1e-6)  # r = tau / dt
    np.testing.assert_array_equal(lif.v_threshold, np.ones(3, dtype=np.float32))
    assert lif.metadata["reset"] == "subtract"


def test_foreign_reset_to_value_lif_is_refused() -> None:
    graph = to_nir(fasnn.FASNN(2, 3, fourier=False))
    graph.nodes["neuron"].metadata = {}
    with pytest.raises(ValueError, match="resets to v_reset"):
        from_nir(graph)


def test_cli_exports_student_layer(tmp_path: Path, capsys) -> None:
    cfg = StudentConfig(hidden=12, encoding=8, decoder=DecoderConfig(hidden=8))
    run = saved_run(tmp_path, "student", cfg, Student(cfg))
    assert export_main(["nir", str(run), "--out", str(tmp_path / "s.nir")]) == 0
    assert "identical spikes on 1536 neuron steps" in capsys.readouterr().out  # 8 x 16 x 12
    graph = nir.read(str(tmp_path / "s.nir"))
    assert graph.nodes["synapse"].weight.shape == (12, 160)


def test_cli_refuses_a_model_without_fasnn_layer(tmp_path: Path, capsys) -> None:
    from hltp.models.cslstm import CSLSTM, CSLSTMConfig

    cfg = CSLSTMConfig()
    run = saved_run(tmp_path, "cslstm", cfg, CSLSTM(cfg))
    assert export_main(["nir", str(run), "--out", str(tmp_path / "c.nir")]) == 2
    assert "one fasnn.FASNN layer; CSLSTM has 0" in capsys.readouterr().err
    assert not (tmp_path / "c.nir").exists()


def test_cli_exports_a_spiking_decoder(tmp_path: Path, capsys) -> None:
    cfg = StudentConfig(hidden=12, encoding=8, readout="spikes", decoder=DecoderConfig(hidden=8, kind="spiking"))
    torch.manual_seed(0)
    run = saved_run(tmp_path, "student", cfg, Student(cfg))
    out = tmp_path / "dec.nir"
    assert export_main(["nir", str(run), "--out", str(tmp_path / "s.nir"), "--decoder-out", str(out)]) == 0
    assert "spiking decoder, 8 recurrent LIF neurons, 25 steps; round trip: identical outputs" in \
        capsys.readouterr().out
    graph = nir.read(str(out))
    assert type(graph.nodes["integrator"]).__name__ == "LI"
    assert ("recurrent", "neuron") in graph.edges and graph.nodes["synapse"].weight.shape == (8, 8 + 5)


def test_decoder_out_refused_without_a_spiking_decoder(tmp_path: Path, capsys) -> None:
    cfg = StudentConfig(hidden=12, encoding=8, decoder=DecoderConfig(hidden=8))
    run = saved_run(tmp_path, "student", cfg, Student(cfg))
    assert export_main(["nir", str(run), "--out", str(tmp_path / "s.nir"), "--decoder-out",
                        str(tmp_path / "d.nir")]) == 2
    assert "no spiking decoder" in capsys.readouterr().err
    assert not (tmp_path / "s.nir").exists()

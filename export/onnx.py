"""ONNX export of any HLTP++ predictor, and its verification with onnxruntime.

Shape legend as :mod:`hltp.data.batch` (B batch, T_h history steps, G grid
cells, A agents), plus M modes, T_f future steps, S spiking steps, H neurons.

The graph's inputs are the model-input fields of :class:`~hltp.data.batch.TrajBatch`
(:data:`INPUT_FIELDS`; ground-truth fields are not inputs), every one with a
dynamic batch axis named ``batch``. Its outputs are ``traj`` (B, M, T_f, 5),
``lat_prob`` (B, n_lat) and ``lon_prob`` (B, n_lon) (absent for a unimodal
decoder), then for each spiking neuron module ``<name>`` of the model
``spikes.<name>`` (S, B, H) and ``v_margin.<name>`` (S, B, H) = V_pre - U0, so
that a host and :func:`verify_onnx` can check spikes against PyTorch.

The exporter is torch's dynamo exporter (``torch.onnx.export(dynamo=True)``):
the spike threshold becomes a plain ``Greater`` (the surrogate lives only in
the backward pass, which is not exported). ``torch.fft.rfft`` exports to ONNX
``DFT``, which onnxruntime runs (torch 2.13 / onnxscript 0.7 / onnxruntime
1.32, tested); ``fasnn`` itself now takes the spectrum as one product with a
fixed DFT basis (faster on CPU), which exports as a ``MatMul``.

Parity (:func:`verify_onnx`): every float output within
``|ort - torch| <= tol * max(1, |torch|)`` (tol = 1e-5: absolute for values up
to 1, relative above, since float32 positions of tens of metres carry ~4e-6 of
rounding); spikes identical except where ``|V_pre - U0| < 1e-5`` in PyTorch.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import logging
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from fasnn import AdaptiveLeaky
from hltp.data.batch import TrajBatch
from hltp_export.adapters import export_view
from hltp_export.samples import model_hist_steps, repeat_to
from hltp.errors import UserError
from hltp_export.streaming import StudentStep, init_state

INPUT_FIELDS = ("hist", "nbr_hist", "nbr_mask", "visual", "visual_weight", "context", "agent_mask")
HEAD_NAMES = ("traj", "lat_prob", "lon_prob")
TOLERANCE = 1e-5
SPIKE_MARGIN = 1e-5


def spiking_neurons(model: nn.Module) -> list[tuple[str, nn.Module]]:
    """(name, module) of every ``fasnn.AdaptiveLeaky`` in ``model``."""
    return [(n, m) for n, m in model.named_modules() if isinstance(m, AdaptiveLeaky)]


class FlatPredictor(nn.Module):
    """A predictor with flat tensor inputs and outputs, as an ONNX graph carries them.

    Ground-truth fields the model must not read at inference are filled with zeros.
    """

    def __init__(self, model: nn.Module, fut_steps: int, multimodal: bool) -> None:
        super().__init__()
        self.model = model
        self.fut_steps = fut_steps
        self.neurons = [n for n, _ in spiking_neurons(model)]
        heads = list(HEAD_NAMES) if multimodal else ["traj"]
        probes = [f"{kind}.{n}" for n in self.neurons for kind in ("spikes", "v_margin")]
        self.output_names = heads + probes

    def forward(self, hist, nbr_hist, nbr_mask, visual, visual_weight, context, agent_mask):
        b = hist.shape[0]
        batch = TrajBatch(
            hist=hist, fut=hist.new_zeros(b, self.fut_steps, 2), fut_mask=hist.new_zeros(b, self.fut_steps),
            nbr_hist=nbr_hist, nbr_mask=nbr_mask, visual=visual, visual_weight=visual_weight,
            context=context, agent_mask=agent_mask,
            lat=torch.zeros(b, dtype=torch.long, device=hist.device),
            lon=torch.zeros(b, dtype=torch.long, device=hist.device),
        )
        records: dict[str, tuple[list[Tensor], list[Tensor]]] = {n: ([], []) for n in self.neurons}
        modules = dict(self.model.named_modules())
        handles = []
        for name in self.neurons:
            def probe(module, _inputs, output, name=name):
                spike, v_pre, _ = output
                records[name][0].append(spike)
                records[name][1].append(v_pre - module.params().threshold)
            handles.append(modules[name].register_forward_hook(probe))
        try:
            pred = self.model(batch)
        finally:
            for h in handles:
                h.remove()
        heads = [pred.traj] if pred.lat_prob is None else [pred.traj, pred.lat_prob, pred.lon_prob]
        probes = []
        for name in self.neurons:
            spikes, margins = records[name]
            probes += [torch.stack(spikes), torch.stack(margins)]  # (S, B, H) each
        return (*heads, *probes)


class ExportError(RuntimeError):
    """The exporter could not trace the model (its traceback is chained)."""


def _summary(e: Exception) -> str:
    """The exporter's own one-line summary of a failure, and where in the model it arose."""
    text = str(e)
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    summary = next((ln for ln in lines if ln.startswith("<class")), lines[0] if lines else type(e).__name__)
    marker = "The following call raised this error:"
    where = lines[lines.index(marker) + 1] if marker in lines[:-1] else ""
    return f"{summary} {where}".strip()


def batch_inputs(batch: TrajBatch) -> dict[str, Tensor]:
    """The graph inputs of ``batch``, by name."""
    return {name: getattr(batch, name) for name in INPUT_FIELDS}


@dataclass
class ExportReport:
    path: str
    model: str
    opset: int | None
    streaming: bool
    inputs: dict[str, list]    # name -> shape, "batch" for the dynamic axis
    outputs: dict[str, list]
    ops: list[str]             # ONNX operator types in the graph
    seconds: float
    size_bytes: int
    verify: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _onnx_export(module: nn.Module, args: tuple, path: Path, input_names: list[str],
                 output_names: list[str], dynamic: tuple, opset: int | None):
    kwargs = {} if opset is None else {"opset_version": opset}
    # The exporter prints its progress and warns about optional packages (torchvision).
    logging.getLogger("torch.onnx").setLevel(logging.ERROR)
    with warnings.catch_warnings(), torch.no_grad(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        program = torch.onnx.export(
            module, args, str(path), dynamo=True, input_names=input_names, output_names=output_names,
            dynamic_shapes=dynamic, verbose=False,
            external_data=False,  # one self-contained file: our models are far below ONNX's 2 GB limit
            **kwargs,
        )
    if program is None:
        raise RuntimeError("torch.onnx.export returned no program")


def _graph_summary(path: Path) -> tuple[int, dict, dict, list[str]]:
    import onnx

    proto = onnx.load(str(path))
    opset = next((o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")), None)

    def shapes(values):
        return {v.name: [d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim] for v in values}

    return opset, shapes(proto.graph.input), shapes(proto.graph.output), sorted({n.op_type for n in proto.graph.node})


def export_onnx(model: nn.Module, sample_batch: TrajBatch, path: str | Path, *, opset: int | None = None,
                streaming: bool = False) -> ExportReport:
    """Export ``model`` (eval mode) to ``path``; ``streaming`` exports the student's single step.

    ``sample_batch`` fixes every size but the batch, which stays dynamic (it
    is tiled to 2 samples if smaller, so the exporter cannot specialise it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = model.eval()
    batch = repeat_to(sample_batch, max(2, len(sample_batch)))
    batch = batch.last_steps(model_hist_steps(model, batch.hist_steps))  # the model's own history
    dim = torch.export.Dim("batch", min=1)
    start = time.perf_counter()
    if streaming and getattr(getattr(model, "cfg", None), "neuromorphic", False):
        raise UserError("the deployable student (model.neuromorphic=true) streams as its NIR graph, one step "
                        "per call in norse or snntorch: hltp-export nir RUN --out F.nir")
    if streaming:
        module = StudentStep(model)
        state = init_state(model, len(batch))
        args = (batch.visual[:, :, 0], batch.visual_weight[:, :, 0], batch.agent_mask, *state.values())
        names = module.input_names
        batch_axis = {"dft_re": 1, "dft_im": 1, "step": None}  # every other tensor: axis 0
        axes = [batch_axis.get(n, 0) for n in names]
        shapes = [None if a is None else {a: dim} for a in axes]
        dynamic = (*shapes[:3], tuple(shapes[3:]))  # forward(visual_t, weight_t, agent_mask, *state)
        out_names = module.output_names
    else:
        with torch.no_grad():
            has_probs = model(batch.index(slice(0, 1))).lat_prob is not None
        module = FlatPredictor(export_view(model), batch.fut_steps, multimodal=has_probs)
        inputs = batch_inputs(batch)
        args, names = tuple(inputs.values()), list(inputs)
        dynamic = tuple({0: dim} for _ in names)
        out_names = module.output_names
    try:
        _onnx_export(module, args, path, names, out_names, dynamic, opset)
    except Exception as e:
        raise ExportError(f"ONNX export of {type(model).__name__} failed: {_summary(e)}") from e
    seconds = time.perf_counter() - start
    got_opset, ins, outs, ops = _graph_summary(path)
    return ExportReport(path=str(path), model=type(model).__name__, opset=got_opset, streaming=streaming,
                        inputs=ins, outputs=outs, ops=ops, seconds=round(seconds, 3),
                        size_bytes=path.stat().st_size)


def ort_session(path: str | Path, threads: int | None = None):
    """An onnxruntime CPU session for ``path`` (``threads`` intra-op threads, default: ort's)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    if threads is not None:
        opts.intra_op_num_threads = threads
    opts.log_severity_level = 3
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def _numpy(t: Tensor) -> np.ndarray:
    return t.detach().cpu().numpy()


@dataclass
class VerifyReport:
    """Parity of an ONNX graph with its PyTorch model on ``samples`` inputs."""

    checker: bool
    samples: int
    source: str
    tolerance: float
    max_abs_err: dict[str, float] = field(default_factory=dict)     # per float output
    max_scaled_err: dict[str, float] = field(default_factory=dict)  # |err| / max(1, |torch|)
    spike_mismatches: int = 0
    spike_mismatches_near_threshold: int = 0
    spikes_compared: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.checker and not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "ok": self.ok}


def _compare_float(report: VerifyReport, name: str, got: np.ndarray, want: np.ndarray) -> None:
    if got.shape != want.shape:
        report.problems.append(f"{name}: shape {got.shape} != {want.shape}")
        return
    err = np.abs(got.astype(np.float64) - want)
    scaled = err / np.maximum(1.0, np.abs(want))
    report.max_abs_err[name] = float(err.max(initial=0.0))
    report.max_scaled_err[name] = float(scaled.max(initial=0.0))
    if not np.isfinite(got).all():
        report.problems.append(f"{name}: non-finite values")
    elif report.max_scaled_err[name] > report.tolerance:
        report.problems.append(f"{name}: error {report.max_scaled_err[name]:.3g} > {report.tolerance:g}")


def _compare_spikes(report: VerifyReport, name: str, got: np.ndarray, want: np.ndarray,
                    margin: np.ndarray) -> None:
    differ = got != want
    near = np.abs(margin) < SPIKE_MARGIN
    report.spikes_compared += want.size
    report.spike_mismatches += int(differ.sum())
    report.spike_mismatches_near_threshold += int((differ & near).sum())
    bad = int((differ & ~near).sum())
    if bad:
        report.problems.append(f"{name}: {bad} spikes differ away from the threshold")


def passes_checker(path: str | Path, report) -> bool:
    """Run ``onnx.checker`` (full check) on ``path``; set ``report.checker``, or add the problem."""
    import onnx

    try:
        onnx.checker.check_model(onnx.load(str(path)), full_check=True)
    except Exception as e:  # onnx raises several checker error types
        report.problems.append(f"onnx.checker: {e}")
        return False
    report.checker = True
    return True


def verify_onnx(model: nn.Module, path: str | Path, batch: TrajBatch, *, source: str = "synthetic",
                tolerance: float = TOLERANCE) -> VerifyReport:
    """Check ``path`` with ``onnx.checker`` and compare onnxruntime with ``model`` on ``batch``."""
    report = VerifyReport(checker=False, samples=len(batch), source=source, tolerance=tolerance)
    if not passes_checker(path, report):
        return report
    session = ort_session(path)
    model = model.eval()
    batch = batch.last_steps(model_hist_steps(model, batch.hist_steps))
    has_probs = any(o.name == "lat_prob" for o in session.get_outputs())
    flat = FlatPredictor(model, batch.fut_steps, multimodal=has_probs)
    inputs = batch_inputs(batch)
    with torch.no_grad():
        want = dict(zip(flat.output_names, (_numpy(t) for t in flat(*inputs.values()))))
    feed = {i.name: _numpy(inputs[i.name]) for i in session.get_inputs()}
    got = dict(zip([o.name for o in session.get_outputs()], session.run(None, feed)))
    for name, value in want.items():
        if name not in got:
            report.problems.append(f"output {name} missing from the graph")
        elif name.startswith("spikes."):
            _compare_spikes(report, name, got[name], value, want["v_margin." + name[len("spikes."):]])
        elif not name.startswith("v_margin."):
            _compare_float(report, name, got[name], value)
    return report


def verify_streaming(student: nn.Module, path: str | Path, batch: TrajBatch, *, source: str = "synthetic",
                     tolerance: float = TOLERANCE) -> VerifyReport:
    """Run the single-step graph as a host would, over one window, against the sequence model.

    The last step's heads must equal ``student(batch)`` and every step's spikes
    the sequence model's spikes (except within 1e-5 of the threshold). With
    ``velocity_anchor`` the step reads the target's positions from agent 0's S
    and the sequence model from ``hist``: ``batch`` must have them equal, as
    prepared data and :func:`~hltp_export.samples.synthetic_batch` do.
    """
    report = VerifyReport(checker=False, samples=len(batch), source=source, tolerance=tolerance)
    if not passes_checker(path, report):
        return report
    student = student.eval()
    session = ort_session(path)
    graph_inputs, step_inputs = [i.name for i in session.get_inputs()], StudentStep(student).input_names
    if graph_inputs != step_inputs:
        report.problems.append(f"graph inputs {graph_inputs} are not the student's step inputs {step_inputs}")
        return report
    out_names = [o.name for o in session.get_outputs()]
    window = student.cfg.hist_steps
    steps = batch.last_steps(window)
    flat = FlatPredictor(student, batch.fut_steps, multimodal="lat_prob" in out_names)
    with torch.no_grad():
        want = dict(zip(flat.output_names, (_numpy(t) for t in flat(*batch_inputs(batch).values()))))
    state = {k: _numpy(v) for k, v in init_state(student, len(batch)).items()}
    spikes = []
    for t in range(window):
        feed = {"visual_t": _numpy(steps.visual[:, :, t]), "weight_t": _numpy(steps.visual_weight[:, :, t]),
                "agent_mask": _numpy(steps.agent_mask), **state}
        got = dict(zip(out_names, session.run(None, feed)))
        spikes.append(got["spike"])
        state = {k: got[f"{k}_next"] for k in state}
    neuron = "snn.neuron"  # the FA-SNN's; a spiking decoder's neurons run inside each step
    _compare_spikes(report, "spike", np.stack(spikes), want[f"spikes.{neuron}"], want[f"v_margin.{neuron}"])
    for name in HEAD_NAMES:
        if name in want:
            _compare_float(report, name, got[name], want[name])
    return report


"""Run folders and checkpoints: written atomically, validated on load.

A run folder (``hltp train --out RUN``) holds ``config.json`` (the resolved
run configuration; its paths relative to the run folder), ``config.toml`` (its
``[train]``, ``[model]`` and ``[objective]`` tables, which ``--config`` accepts), ``metrics.csv`` (one row per epoch) and ``checkpoint.pt``,
the latest state, rewritten atomically at the end of every epoch (and every
``train.checkpoint_every_steps`` steps). A checkpoint is a dict with
``format``, ``kind`` (teacher, student, cslstm), ``config`` (the run config),
``model`` and ``objective`` state dicts (the objective holds the KDM sigmas),
``optimizer``, ``scheduler``, ``rng`` (python, numpy, torch), ``epoch``,
``step_in_epoch``, ``global_step``, ``finished`` and the metrics ``history``.

Checkpoints hold plain data only (tensors, numbers, strings, lists, dicts; the
RNG states as tensors and numbers) and are read with ``torch.load(...,
weights_only=True)``, so a shared run folder cannot run code on the machine that
loads it: a file whose pickle names anything else is refused, never executed.
Checkpoints of the first format (``hltp-run/1``) pickled numpy's RNG state and
are refused the same way; :func:`convert_checkpoint` (``hltp checkpoint convert
RUN --trust-checkpoint``) rewrites a trusted one in the current format.

:func:`load_model` (and :func:`rebuild_model` below it) is the one way a model
comes back from a run: its kind, its config from the checkpoint, its weights.
"""

from __future__ import annotations

import pickle
import random
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hltp.config import from_dict
from hltp.errors import UserError
from hltp.io import atomic_torch_save
from hltp.models import registry as model_registry

FORMAT = "hltp-run/2"
OLD_FORMATS = ("hltp-run/1",)  # pickled numpy objects: convert with --trust-checkpoint
CHECKPOINT_NAME = "checkpoint.pt"
CONFIG_NAME = "config.json"
CONFIG_TOML_NAME = "config.toml"  # the same config as --config reads it
METRICS_NAME = "metrics.csv"


def checkpoint_path(run: str | Path) -> Path:
    """``RUN/checkpoint.pt`` for a run folder; a ``.pt`` file is taken as is."""
    run = Path(run)
    return run if run.suffix == ".pt" else run / CHECKPOINT_NAME


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    atomic_torch_save({"format": FORMAT, **payload}, path)


def _refused_global(error: Exception) -> str:
    """The global a weights-only load refused, from torch's message ("" if none is named)."""
    found = re.search(r"GLOBAL ([\w.]+)", str(error))
    return found.group(1) if found else ""


def _read(path: Path, role: str, trust: bool) -> Any:
    try:
        return torch.load(path, map_location="cpu", weights_only=not trust)
    except pickle.UnpicklingError as e:
        refused = _refused_global(e)
        raise UserError(
            f"{role} {path}: refused to load: its pickle names {refused or 'a non-plain object'}, "
            f"which a weights-only load does not allow (it could run code). A checkpoint of an older hltp (format {OLD_FORMATS[-1]}) "
            f"looks like this; if you trust the file, convert it once with "
            f"'hltp checkpoint convert {path.parent if path.name == CHECKPOINT_NAME else path} "
            f"--trust-checkpoint'") from None
    except Exception as e:  # torch raises many types for truncated or foreign files
        raise UserError(f"{role} {path}: not a readable checkpoint ({type(e).__name__})") from None


def load_checkpoint(run: str | Path, *, expected_kind: str | None = None,
                    role: str = "checkpoint") -> dict[str, Any]:
    """The checkpoint of ``run``, read as plain data (``weights_only=True``).

    Missing, corrupt, unsafe or wrong-kind files are :class:`UserError`;
    ``role`` names the file in messages (e.g. ``"--teacher"``).
    """
    path = checkpoint_path(run)
    if not path.is_file():
        raise UserError(f"{role} {path}: checkpoint not found (is this a run folder of 'hltp train'?)")
    ckpt = _read(path, role, trust=False)
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise UserError(f"{role} {path}: not an hltp run checkpoint (format {FORMAT} expected)")
    if expected_kind is not None and ckpt["kind"] != expected_kind:
        raise UserError(f"{role} {path}: is a {ckpt['kind']} checkpoint, expected a {expected_kind}")
    return ckpt


def convert_checkpoint(run: str | Path, out: str | Path | None = None) -> Path:
    """Rewrite a *trusted* checkpoint of an older format as plain data; returns the new file.

    This unpickles the file with ``weights_only=False``, which runs any code it
    carries: only for files you made or trust. ``out`` defaults to the file itself.
    """
    path = checkpoint_path(run)
    if not path.is_file():
        raise UserError(f"{path}: checkpoint not found (is this a run folder of 'hltp train'?)")
    ckpt = _read(path, "checkpoint", trust=True)
    if not isinstance(ckpt, dict) or ckpt.get("format") not in (FORMAT, *OLD_FORMATS):
        raise UserError(f"{path}: not an hltp run checkpoint")
    ckpt = dict(ckpt)
    ckpt.pop("format")
    for rank in ckpt.get("ranks", []):
        rank["rng"] = plain_rng_state(rank["rng"])
    target = Path(out) if out is not None else path
    save_checkpoint(target, ckpt)
    return target


def plain_rng_state(state: dict[str, Any]) -> dict[str, Any]:
    """An RNG state of :func:`rng_state` or of the first format (python and numpy tuples)
    as tensors and numbers."""
    py, npy = state["python"], state["numpy"]
    if isinstance(py, tuple):
        py = {"version": int(py[0]), "state": torch.tensor(py[1], dtype=torch.int64),
              "gauss": py[2]}
    if isinstance(npy, tuple):
        npy = {"name": str(npy[0]), "key": torch.from_numpy(np.asarray(npy[1], np.int64)),
               "pos": int(npy[2]), "has_gauss": int(npy[3]), "cached_gaussian": float(npy[4])}
    return {**state, "python": py, "numpy": npy}


def rng_state() -> dict[str, Any]:
    """The python, numpy and torch (and CUDA) RNG states, as tensors and numbers."""
    state = {"python": random.getstate(), "numpy": np.random.get_state(),
             "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return plain_rng_state(state)


def set_rng_state(state: dict[str, Any]) -> None:
    py, npy = state["python"], state["numpy"]
    random.setstate((py["version"], tuple(py["state"].tolist()), py["gauss"]))
    np.random.set_state((npy["name"], npy["key"].numpy().astype(np.uint32), npy["pos"],
                         npy["has_gauss"], npy["cached_gaussian"]))
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def load_state(module: torch.nn.Module, state: dict, what: str, path: Path) -> None:
    """``module.load_state_dict(state)``, a mismatch reported as a :class:`UserError`."""
    try:
        module.load_state_dict(state)
    except RuntimeError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise UserError(f"{path}: {what} weights do not fit the model built from its config ({first})") from None


def rebuild_model(kind: str, model_config: dict[str, Any], state: dict, *, registry=None,
                  source: str | Path = "checkpoint") -> tuple[torch.nn.Module, Any]:
    """``(model, typed model config)`` stored as ``(kind, to_dict(config), state_dict)``, in eval mode.

    ``registry`` (default :mod:`hltp.models.registry`) gives ``MODEL_KINDS``,
    ``default_config`` and ``build_model``; an unknown kind or weights that do
    not fit the config are :class:`UserError` naming ``source``.
    """
    registry = registry or model_registry
    if kind not in registry.MODEL_KINDS:
        raise UserError(f"{source}: unknown model kind {kind!r}")
    cfg = from_dict(type(registry.default_config(kind)), model_config)
    model = registry.build_model(kind, cfg)
    load_state(model, state, kind, source)
    return model.eval(), cfg


def load_model(run: str | Path, *, registry=None, expected_kind: str | None = None,
               role: str = "run") -> tuple[torch.nn.Module, dict[str, Any], Any]:
    """``(model, checkpoint, typed model config)`` of a run folder (see :func:`load_checkpoint`)."""
    ckpt = load_checkpoint(run, expected_kind=expected_kind, role=role)
    model, cfg = rebuild_model(ckpt["kind"], ckpt["config"]["model"], ckpt["model"], registry=registry,
                               source=checkpoint_path(run))
    return model, ckpt, cfg

"""Teacher-output cache for KDM: the frozen teacher's predictions, computed once per sample.

The KDM teacher is frozen and in eval mode (no dropout, batch norm on its
running statistics) and every training batch is a pure function of its sample
indices (``SampleSet.batch``; the one random transform, ``train.mirror``, mirrors
the cached rows with their batch: :mod:`hltp.data.mirror`), so the teacher's output
for a sample is the same every epoch. This module computes it
once per sample of a split, stores it as memory-mapped ``.npy`` arrays and
serves it with the batch: :class:`TaughtSamples` wraps a split so that
``batch(idx)`` returns a :class:`TaughtBatch`, a ``TrajBatch`` that also
carries those rows, and :class:`hltp.training.distill.KDMDistiller` reads the teacher's
prediction from it instead of running the teacher. The trainer, the seeded
epoch order, ``--resume`` and DDP sharding are unchanged: they only ever see
sample indices.

Layout (``<base>/teacher_outputs/<split>-<key[:16]>/``, base the run folder by
default)::

    traj.npy      (N, M, T_f, 5) float32  the teacher's Gaussian parameters
    lat.npy       (N, n_lat) float32      P(lat); (N, 0) for a unimodal teacher
    lon.npy       (N, n_lon) float32      P(lon); (N, 0) for a unimodal teacher
    indices.npy   (N,) int64              the split's sample indices of the rows, sorted
    meta.json     the full key and what it was computed from; written last

The key (:func:`cache_key`) is a SHA-256 over the teacher's weights and model
config (:func:`teacher_hash`: the loaded tensors, so rewriting a checkpoint
with the same weights keeps the cache and a teacher trained further does not),
the dataset's content hash (``manifest["hash"]``), the split and the sample
indices. A folder with another key is never read; it is rebuilt. The folder is
built in a temporary sibling and appears only by a rename
(:func:`hltp.data.cache.atomic_directory`), so a killed build leaves nothing
that is later trusted.

>>> k1 = cache_key("t", "d", "train", np.arange(3))
>>> k1 == cache_key("t", "d", "train", np.arange(3)), k1 == cache_key("t2", "d", "train", np.arange(3))
(True, False)
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from hltp.data.batch import TrajBatch
from hltp.data.cache import atomic_directory
from hltp.runtime.distributed import DistEnv, barrier
from hltp.errors import UserError
from hltp.models.output import Prediction

FORMAT = 1  # bump when the layout or the stored quantities change
FOLDER = "teacher_outputs"
META = "meta.json"
ARRAYS = ("traj", "lat", "lon")


@dataclass
class TaughtBatch(TrajBatch):
    """A training batch with the frozen teacher's prediction of each of its samples."""

    teacher_traj: Tensor  # (B, M, T_f, 5)
    teacher_lat: Tensor   # (B, n_lat), (B, 0) for a unimodal teacher
    teacher_lon: Tensor   # (B, n_lon), (B, 0) for a unimodal teacher

    def teacher_prediction(self) -> Prediction:
        unimodal = self.teacher_lat.shape[1] == 0
        return Prediction(traj=self.teacher_traj, lat_prob=None if unimodal else self.teacher_lat,
                          lon_prob=None if unimodal else self.teacher_lon)


def teacher_hash(teacher: nn.Module, model_config: dict[str, Any]) -> str:
    """SHA-256 of the teacher's model config and of every tensor of its state dict."""
    h = hashlib.sha256(json.dumps(model_config, sort_keys=True, default=str).encode())
    for name, t in sorted(teacher.state_dict().items()):
        t = t.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def cache_key(teacher_sha: str, data_hash: str, split: str, indices: np.ndarray) -> str:
    """SHA-256 of the format, the teacher, the dataset, the split and its sample indices."""
    idx = np.ascontiguousarray(indices, dtype=np.int64)
    payload = {"format": FORMAT, "teacher": teacher_sha, "data": data_hash, "split": split,
               "indices": hashlib.sha256(idx.tobytes()).hexdigest()}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def cache_folder(base: str | Path, split: str, key: str) -> Path:
    return Path(base) / FOLDER / f"{split}-{key[:16]}"


class TeacherOutputs:
    """The rows of a complete cache folder, looked up by sample index."""

    def __init__(self, folder: Path, meta: dict[str, Any]) -> None:
        self.folder, self.meta = Path(folder), meta
        self.indices = np.load(self.folder / "indices.npy")
        self.arrays = {k: np.load(self.folder / f"{k}.npy", mmap_mode="r") for k in ARRAYS}

    def __len__(self) -> int:
        return len(self.indices)

    def rows(self, idx: np.ndarray) -> dict[str, Tensor]:
        """``teacher_traj``, ``teacher_lat``, ``teacher_lon`` of the samples at ``idx``."""
        idx = np.asarray(idx, dtype=np.int64)
        pos = np.searchsorted(self.indices, idx)
        if len(idx) and (pos.max() >= len(self.indices) or not np.array_equal(self.indices[pos], idx)):
            raise KeyError(f"{self.folder}: the cache holds no teacher output for some requested samples")
        return {f"teacher_{k}": torch.from_numpy(np.ascontiguousarray(a[pos])) for k, a in self.arrays.items()}


class TaughtSamples:
    """A SampleSet whose ``batch(idx)`` is a :class:`TaughtBatch` with the cached teacher rows."""

    def __init__(self, samples, outputs: TeacherOutputs) -> None:
        self.samples, self.outputs = samples, outputs

    def __len__(self) -> int:
        return len(self.samples)

    def batch(self, idx: np.ndarray) -> TaughtBatch:
        base = self.samples.batch(idx)
        fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(TrajBatch)}
        return TaughtBatch(**fields, **self.outputs.rows(idx))


def open_cache(folder: Path, key: str) -> TeacherOutputs | None:
    """The cache at ``folder`` if it is complete and has ``key``; None otherwise."""
    try:
        meta = json.loads((folder / META).read_text())
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    if meta.get("key") != key:
        return None
    try:
        outputs = TeacherOutputs(folder, meta)
    except (OSError, ValueError):
        return None
    if any(len(a) != len(outputs) for a in outputs.arrays.values()):
        return None
    return outputs


@torch.inference_mode()
def build_cache(folder: Path, key: str, teacher: nn.Module, samples, indices: np.ndarray, *,
                batch_size: int, device: str = "cpu", info: dict[str, Any] | None = None) -> None:
    """Run ``teacher`` (eval mode) over ``samples`` at ``indices`` into a new cache at ``folder``."""
    indices = np.sort(np.asarray(indices, dtype=np.int64))
    if len(indices) == 0:
        raise UserError(f"{folder}: no samples to cache teacher outputs for")
    was_training = teacher.training
    teacher.eval()
    try:
        with atomic_directory(folder) as tmp:
            np.save(tmp / "indices.npy", indices)
            arrays: dict[str, np.ndarray] = {}
            for start in range(0, len(indices), batch_size):
                chunk = indices[start:start + batch_size]
                pred = teacher(samples.batch(chunk).to(device))
                b = len(chunk)
                values = {"traj": pred.traj,
                          "lat": pred.lat_prob if pred.lat_prob is not None else pred.traj.new_zeros(b, 0),
                          "lon": pred.lon_prob if pred.lon_prob is not None else pred.traj.new_zeros(b, 0)}
                for name, value in values.items():
                    if name not in arrays:
                        arrays[name] = np.lib.format.open_memmap(
                            tmp / f"{name}.npy", mode="w+", dtype=np.float32,
                            shape=(len(indices), *value.shape[1:]))
                    arrays[name][start:start + b] = value.float().cpu().numpy()
            for a in arrays.values():
                a.flush()
            del arrays  # close the maps before the folder is renamed
            meta = {"format": FORMAT, "key": key, "samples": int(len(indices)), **(info or {})}
            (tmp / META).write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    finally:
        teacher.train(was_training)


def remove_stale(base: str | Path, split: str, keep: Path) -> None:
    """Remove the other caches of ``split`` under ``base`` (a run folder's earlier teachers)."""
    for old in (Path(base) / FOLDER).glob(f"{split}-*"):
        if old != keep and old.is_dir():
            shutil.rmtree(old, ignore_errors=True)


def taught_split(samples, *, split: str, indices: np.ndarray, teacher: nn.Module, teacher_sha: str,
                 data_hash: str, base: str | Path, env: DistEnv, batch_size: int,
                 prune: bool = True) -> TaughtSamples:
    """``samples`` with the teacher's outputs at ``indices``, from the cache under ``base``.

    Rank 0 builds a missing or outdated cache while the other ranks wait; then
    every rank maps the same files. ``prune`` removes this split's caches of
    other keys (a run folder's; not a shared folder's).
    """
    indices = np.unique(np.asarray(indices, dtype=np.int64))
    key = cache_key(teacher_sha, data_hash, split, indices)
    folder = cache_folder(base, split, key)
    if env.is_main and open_cache(folder, key) is None:
        build_cache(folder, key, teacher, samples, indices, batch_size=batch_size, device=env.device,
                    info={"split": split, "data": data_hash, "teacher": teacher_sha})
        if prune:
            remove_stale(base, split, folder)
    barrier(env)
    outputs = open_cache(folder, key)
    if outputs is None:
        raise UserError(f"{folder}: the teacher-output cache could not be read after it was built")
    return TaughtSamples(samples, outputs)

"""Left/right mirroring of a batch: the augmentation of ``--set train.mirror=true``.

A highway seen in a mirror is still a highway: ``x -> -x`` (lateral), the left
and right lane-change classes swapped, the neighbour grid's left and right
lanes swapped (cell ``lane * 13 + row`` -> ``(2 - lane) * 13 + row``), and in
the scene tensors every lateral quantity negated: S's lateral offset, M's
heading (difference). The visual-pooling weights H depend only on the absolute
bearing of a neighbour, which mirroring keeps, so they move with their cells
unchanged. A KDM batch (:class:`hltp.training.teacher_cache.TaughtBatch`) also
carries the teacher's prediction of each sample, mirrored the same way: mean
``x`` and correlation ``rho`` negated, the lateral probabilities and the
modes (``m = lon * n_lat + lat``) swapped left for right.

Every step is a sign flip or a swap, so mirroring twice is exactly the identity
(``tests/test_mirror.py``).

>>> GRID_MIRROR[:3].tolist(), GRID_MIRROR[13:16].tolist(), LAT_MIRROR.tolist()
([26, 27, 28], [13, 14, 15], [0, 2, 1])
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from torch import Tensor

from hltp.data.batch import GRID_CELLS, GRID_LANES, GRID_ROWS, TrajBatch

LAT_MIRROR = np.array([0, 2, 1])  # keep, left, right -> keep, right, left
GRID_MIRROR = np.array([(GRID_LANES - 1 - g // GRID_ROWS) * GRID_ROWS + g % GRID_ROWS
                        for g in range(GRID_CELLS)])
AGENT_MIRROR = np.concatenate([[0], 1 + GRID_MIRROR])  # agent 0 is the target
MIRROR_STREAM = 0x6D6972  # keeps the coin flips apart from every other seeded stream


def _negate(t: Tensor, which: Tensor, channel: int) -> Tensor:
    """``t`` with last-axis ``channel`` negated on the samples ``which`` (B,) bool."""
    out = t.clone()
    out[which, ..., channel] = -out[which, ..., channel]
    return out


def _permute(t: Tensor, which: Tensor, perm: np.ndarray, axis: int = 1) -> Tensor:
    """``t`` with ``axis`` reordered by ``perm`` on the samples ``which``."""
    out = t.clone()
    index = torch.as_tensor(perm, device=t.device)
    out[which] = t[which].index_select(axis, index)
    return out


def mode_mirror(n_modes: int, n_lat: int) -> np.ndarray:
    """The mode order of a mirrored prediction (``m = lon * n_lat + lat``); 1 mode stays."""
    if n_modes == 1:
        return np.zeros(1, np.int64)
    lon, lat = np.divmod(np.arange(n_modes), n_lat)
    return lon * n_lat + LAT_MIRROR[lat]


def mirror_batch(batch: TrajBatch, which: Tensor | None = None) -> TrajBatch:
    """``batch`` with the samples ``which`` ((B,) bool; all if None) mirrored left/right."""
    if which is None:
        which = torch.ones(len(batch), dtype=torch.bool, device=batch.hist.device)
    which = which.to(batch.hist.device)
    lat_map = torch.as_tensor(LAT_MIRROR, device=batch.lat.device)
    changes = {
        "hist": _negate(batch.hist, which, 0),                                    # (B, T_h, 2)
        "fut": _negate(batch.fut, which, 0),                                      # (B, T_f, 2)
        "nbr_hist": _negate(_permute(batch.nbr_hist, which, GRID_MIRROR), which, 0),  # (B, G, T_h, 2)
        "nbr_mask": _permute(batch.nbr_mask, which, GRID_MIRROR),                 # (B, G)
        "visual": _negate(_permute(batch.visual, which, AGENT_MIRROR), which, 0),  # (B, A, T_h, 4)
        "visual_weight": _permute(batch.visual_weight, which, AGENT_MIRROR),      # (B, A, T_h)
        "context": _negate(_permute(batch.context, which, AGENT_MIRROR), which, 1),  # (B, A, T_h, 2)
        "agent_mask": _permute(batch.agent_mask, which, AGENT_MIRROR),            # (B, A)
        "lat": torch.where(which, lat_map[batch.lat], batch.lat),                 # (B,)
    }
    teacher_traj = getattr(batch, "teacher_traj", None)
    if teacher_traj is not None:
        # Teacher rows of a KDM batch: (B, M, T_f, 5) mu_x, mu_y, sigma_x, sigma_y, rho.
        n_lat = batch.teacher_lat.shape[1]
        traj = _permute(teacher_traj, which, mode_mirror(teacher_traj.shape[1], n_lat or 1))
        changes["teacher_traj"] = _negate(_negate(traj, which, 0), which, 4)
        if n_lat:
            changes["teacher_lat"] = _permute(batch.teacher_lat, which, LAT_MIRROR)
    return dataclasses.replace(batch, **changes)


def random_mirror(batch: TrajBatch, seed: int, epoch: int, step: int, rank: int = 0) -> TrajBatch:
    """``batch`` with each sample mirrored with probability 1/2.

    The coin flips depend only on ``(seed, epoch, step, rank)``, never on a global RNG,
    so a resumed run mirrors exactly the samples an uninterrupted one does.
    """
    flips = np.random.default_rng([seed, epoch, step, rank, MIRROR_STREAM]).random(len(batch)) < 0.5
    return mirror_batch(batch, torch.from_numpy(flips))

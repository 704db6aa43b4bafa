"""The batch every model consumes: named tensors, never a positional tuple.

Shape legend: B batch, T_h history steps (16 at 5 Hz = 3 s, the present
included as the last step), T_f future steps (25 = 5 s), G = 39 neighbour-grid
cells (13 longitudinal x 3 lanes), A = 1 + G agents (agent 0 is the target,
agent 1 + g is the vehicle in grid cell g).

Coordinates are metres in the target's frame at the present: x lateral
(positive to the right, the NGSIM convention), y longitudinal (positive in the
driving direction); the target is at (0, 0) at the last history step.

Grid cell ``g = lane * 13 + row``: ``lane`` 0 left, 1 own, 2 right; ``row`` 0
is 90 ft behind ... 12 is 90 ft ahead (CS-LSTM's order, so cell 19 is the
target's own cell and always empty).

Lateral maneuver classes: 0 keep lane, 1 left, 2 right. Longitudinal: 0 normal,
1 brake, 2 accelerate (only in the 3-class variant).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
from torch import Tensor

GRID_ROWS = 13
GRID_LANES = 3
GRID_CELLS = GRID_ROWS * GRID_LANES
# The target's own cell (own lane, middle row): cell g = lane * 13 + row, so 19;
# no neighbour is ever there.
TARGET_CELL = 1 * GRID_ROWS + GRID_ROWS // 2
AGENTS = 1 + GRID_CELLS
STEP_S = 0.2  # one step of every time axis, history and future: 5 Hz

# Fields with a history time axis, and where it is (for windowing transforms).
HISTORY_FIELDS = {"hist": 1, "nbr_hist": 2, "visual": 2, "visual_weight": 2, "context": 2}


@dataclass
class TrajBatch:
    hist: Tensor           # (B, T_h, 2) target positions
    fut: Tensor            # (B, T_f, 2) target future positions (ground truth)
    fut_mask: Tensor       # (B, T_f) float, 1 where the future step exists
    nbr_hist: Tensor       # (B, G, T_h, 2) neighbour positions per grid cell, 0 where empty
    nbr_mask: Tensor       # (B, G) bool, cell holds a neighbour with a full history
    visual: Tensor         # (B, A, T_h, 4) visual vectors S (see hltp.data.scene)
    visual_weight: Tensor  # (B, A, T_h) visual-sector weights H, S~ = H * S
    context: Tensor        # (B, A, T_h, 2) context matrices M: speed and heading differences
    agent_mask: Tensor     # (B, A) bool, agent 0 always True
    lat: Tensor            # (B,) int64 lateral maneuver class
    lon: Tensor            # (B,) int64 longitudinal maneuver class

    def __post_init__(self) -> None:
        b = self.hist.shape[0]
        for f in dataclasses.fields(self):
            t = getattr(self, f.name)
            if t.shape[0] != b:
                raise ValueError(f"TrajBatch.{f.name} has batch size {t.shape[0]}, expected {b}")

    def __len__(self) -> int:
        return self.hist.shape[0]

    @property
    def hist_steps(self) -> int:
        return self.hist.shape[1]

    @property
    def fut_steps(self) -> int:
        return self.fut.shape[1]

    def to(self, device: torch.device | str) -> "TrajBatch":
        return self.apply(lambda t: t.to(device, non_blocking=True))

    def apply(self, fn) -> "TrajBatch":
        """A new batch of the same type with ``fn`` applied to every tensor."""
        return type(self)(**{f.name: fn(getattr(self, f.name)) for f in dataclasses.fields(self)})

    def index(self, idx: Tensor | slice) -> "TrajBatch":
        """The samples at ``idx`` (a slice, bool mask or index tensor)."""
        return self.apply(lambda t: t[idx])

    def last_steps(self, n: int) -> "TrajBatch":
        """The batch with only the last ``n`` history steps (the present kept).

        The student sees ``last_steps(8)``: 1.5 s of history.
        """
        if not 1 <= n <= self.hist_steps:
            raise ValueError(f"last_steps: n must be in 1..{self.hist_steps}, got {n}")
        changes = {}
        for name, axis in HISTORY_FIELDS.items():
            t = getattr(self, name)
            changes[name] = t.narrow(axis, t.shape[axis] - n, n)
        return dataclasses.replace(self, **changes)

    @staticmethod
    def cat(batches: list["TrajBatch"]) -> "TrajBatch":
        names = [f.name for f in dataclasses.fields(TrajBatch)]
        return TrajBatch(**{n: torch.cat([getattr(b, n) for b in batches]) for n in names})

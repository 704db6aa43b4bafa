"""Which (vehicle, frame) rows are samples, and the 5 Hz windows around them.

The rule is CS-LSTM's (Deo & Trivedi 2018, ``preprocess_data.m`` and
``utils.py`` of nachiket92/conv-social-pooling), kept rule for rule:

* tracks are 10 Hz; windows are sampled every ``step_frames = 2`` frames
  (5 Hz, ``utils.py``'s ``d_s = 2``);
* a sample may sit at every 10 Hz frame of a vehicle whose track holds the
  full 3 s history, i.e. the frame 30 frames back (``preprocess_data.m``:
  ``tracks{..}(1,31) <= t``), giving 16 history points with the present last
  (``utils.py``'s ``getHistory``: ``vehTrack[idx-30:idx+1:2]``);
* the future is 5 s, 25 points at t+0.2 s ... t+5 s (``getFuture``). CS-LSTM
  keeps samples with a partial future (``tracks{..}(1,end) > t+1``) and masks
  the missing steps (``op_mask``); STDAN (``preprocess_data_.m``,
  ``vehTrack(30+1:end-50, :)``) and the shared data README's constant-velocity
  figure require the full 5 s. **Full future is our default**
  (``require_full_future=True``); ``False`` gives CS-LSTM's partial futures,
  with ``fut_avail`` (the number of existing future points, >= 1) feeding
  ``TrajBatch.fut_mask``.

One deliberate difference: CS-LSTM slices a track by row index, so a track with
a gap in its frame numbers would silently glue two pieces together. We cut
tracks into *segments* of consecutive frames and never let a window span a gap.

>>> import numpy as np
>>> rec = np.zeros(100, np.int32); veh = np.ones(100, np.int64); frame = np.arange(100)
>>> start, end = segment_bounds(rec, veh, frame)
>>> rows, avail = sample_rows(start, end, SampleConfig())
>>> int(rows[0]), int(rows[-1]), len(rows)   # 30 frames back, 50 frames ahead
(30, 49, 20)
>>> history_offsets(SampleConfig())[:3], int(future_offsets(SampleConfig())[-1])
(array([-30, -28, -26]), 50)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hltp.config import Size
from hltp.errors import UserError


@dataclass
class SampleConfig:
    """Windows of a sample, in 5 Hz points and 10 Hz frames."""

    hist_steps: Size = 16             # history points incl. the present (3 s at 5 Hz)
    fut_steps: Size = 25              # future points (5 s at 5 Hz)
    step_frames: Size = 2           # 10 Hz frames per window point (CS-LSTM d_s)
    require_full_future: bool = True  # False: CS-LSTM's partial futures via fut_mask

    @property
    def hist_frames(self) -> int:
        """Frames between the first history point and the present (30)."""
        return (self.hist_steps - 1) * self.step_frames

    @property
    def fut_frames(self) -> int:
        """Frames between the present and the last future point (50)."""
        return self.fut_steps * self.step_frames


def history_offsets(cfg: SampleConfig) -> np.ndarray:
    """Row offsets of the history points from the present, oldest first, 0 last."""
    return cfg.step_frames * (np.arange(cfg.hist_steps) - (cfg.hist_steps - 1))


def future_offsets(cfg: SampleConfig) -> np.ndarray:
    """Row offsets of the future points from the present (2, 4, ..., 50)."""
    return cfg.step_frames * np.arange(1, cfg.fut_steps + 1)


def segment_bounds(recording: np.ndarray, vehicle: np.ndarray,
                   frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the first row and one past the last row of its segment.

    A segment is a run of rows of one (recording, vehicle) with consecutive
    frame numbers; rows must be sorted by (recording, vehicle, frame).
    """
    n = len(frame)
    new = np.ones(n, bool)
    if n > 1:
        new[1:] = ((recording[1:] != recording[:-1]) | (vehicle[1:] != vehicle[:-1])
                   | (frame[1:] != frame[:-1] + 1))
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], n)
    seg = np.cumsum(new) - 1
    return starts[seg], ends[seg]


def has_full_history(rows: np.ndarray, seg_start: np.ndarray, cfg: SampleConfig) -> np.ndarray:
    """Whether each row has its segment's frame ``hist_frames`` back (CS-LSTM's 3 s rule)."""
    return rows - seg_start[rows] >= cfg.hist_frames


def future_available(rows: np.ndarray, seg_end: np.ndarray, cfg: SampleConfig) -> np.ndarray:
    """How many of the ``fut_steps`` future points exist in each row's segment."""
    ahead = seg_end[rows] - 1 - rows
    return np.minimum(cfg.fut_steps, ahead // cfg.step_frames)


def sample_rows(seg_start: np.ndarray, seg_end: np.ndarray,
                cfg: SampleConfig) -> tuple[np.ndarray, np.ndarray]:
    """The rows that are samples and their number of future points.

    Returns ``(rows, fut_avail)``, rows ascending (so grouped by vehicle).
    """
    rows = np.arange(len(seg_start))
    avail = future_available(rows, seg_end, cfg)
    need = cfg.fut_steps if cfg.require_full_future else 1
    keep = has_full_history(rows, seg_start, cfg) & (avail >= need)
    return rows[keep], avail[keep]


def lookup_rows(recording: np.ndarray, vehicle: np.ndarray, frame: np.ndarray,
                q_recording: np.ndarray, q_vehicle: np.ndarray, q_frame: np.ndarray) -> np.ndarray:
    """Row of each queried (recording, vehicle, frame) in sorted tracks, -1 if absent."""
    if len(frame) == 0:
        return np.full(len(q_frame), -1, np.int64)
    vmin, vspan = int(vehicle.min()), int(vehicle.max() - vehicle.min()) + 1
    fmin, fspan = int(frame.min()), int(frame.max() - frame.min()) + 1
    if (int(recording.max()) + 1) * vspan * fspan >= 2**62:
        raise UserError(f"sample lookup: range too large for int64 keys: vehicle ids "
                        f"{vmin}..{int(vehicle.max())}, frames {fmin}..{int(frame.max())}; "
                        "are frames 10 Hz frame numbers?")

    def key(r, v, f):
        return (r.astype(np.int64) * vspan + (v - vmin)) * fspan + (f - fmin)

    inside = ((q_vehicle >= vmin) & (q_vehicle < vmin + vspan)
              & (q_frame >= fmin) & (q_frame < fmin + fspan))
    keys = key(recording, vehicle, frame)
    q = key(q_recording, np.where(inside, q_vehicle, vmin), np.where(inside, q_frame, fmin))
    pos = np.minimum(np.searchsorted(keys, q), len(keys) - 1)
    return np.where(inside & (keys[pos] == q), pos, -1)

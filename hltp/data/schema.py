"""The canonical track schema, and every raw column, unit and frame period, named once.

Readers (``hltp.data.readers.ngsim``, ``highd``, ``mat``, ``csv``) rename and convert at
the edge; everything downstream sees only :class:`Tracks`:

* one row per vehicle per 10 Hz frame (:data:`FRAME_PERIOD_S`), sorted by
  (recording, vehicle, frame);
* metres, m/s, m/s^2 (raw feet are multiplied by :data:`FT`; the community's
  15-ft grid rules stay exact as ``15 * FT`` metres);
* ``x`` lateral, positive to the right of the driving direction (NGSIM
  ``Local_X``: distance from the left road edge); ``y`` longitudinal, positive
  in the driving direction (NGSIM ``Local_Y``);
* ``lane`` 1 = leftmost lane, increasing to the right (NGSIM ``Lane_ID``);
  -1 unknown. ``v_class`` -1 unknown; ``a``, ``length``, ``width`` NaN unknown.

>>> t = Tracks.empty()
>>> len(t), t.x.dtype, t.lane.dtype
(0, dtype('float64'), dtype('int16'))
>>> round(15 * FT, 3)
4.572
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from hltp.data.batch import GRID_CELLS

# --- Units and rates ----------------------------------------------------------
FT = 0.3048            # metres per foot (international foot)
MS = 1e-3              # seconds per millisecond (NGSIM Global_Time)
FRAME_PERIOD_S = 0.1   # the pipeline's rate: 10 Hz, NGSIM's native rate
NGSIM_PERIOD_S = 15 * 60  # one NGSIM recording (file) spans 15 minutes; ids restart per period
# Period starts (Global_Time - Frame_ID * 0.1 s) closer than this are one recording period
# (the start is constant within a period up to clock jitter; periods are minutes apart).
PERIOD_START_GAP_S = 60.0
HIGHD_FRAME_RATE_HZ = 25.0  # highD's rate (the reader uses each recordingMeta's frameRate)

# --- NGSIM --------------------------------------------------------------------
# The original whitespace-separated trajectories-*.txt (no header), in file order.
# Units: feet, ft/s, ft/s^2; Global_Time ms since epoch; Time_Headway s.
NGSIM_RAW_COLUMNS = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time",
    "Local_X", "Local_Y", "Global_X", "Global_Y",
    "v_Length", "v_Width", "v_Class", "v_Vel", "v_Acc", "Lane_ID",
    "Preceding", "Following", "Space_Headway", "Time_Headway",
)
# The later data.transportation.gov CSV (with a header row), in file order.
NGSIM_CSV_COLUMNS = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time",
    "Local_X", "Local_Y", "Global_X", "Global_Y",
    "v_length", "v_Width", "v_Class", "v_Vel", "v_Acc", "Lane_ID",
    "O_Zone", "D_Zone", "Int_ID", "Section_ID", "Direction", "Movement",
    "Preceding", "Following", "Space_Headway", "Time_Headway", "Location",
)
# NGSIM name -> Tracks field (the other raw columns are read and checked, not kept;
# the CSV's "v_length" is renamed "v_Length" first).
NGSIM_TO_TRACKS = {
    "Vehicle_ID": "vehicle", "Frame_ID": "frame", "Local_X": "x", "Local_Y": "y",
    "v_Vel": "v", "v_Acc": "a", "Lane_ID": "lane", "v_Length": "length",
    "v_Width": "width", "v_Class": "v_class",
}
# NGSIM columns in feet (or ft/s, ft/s^2) that become metres.
NGSIM_FEET_COLUMNS = ("Local_X", "Local_Y", "v_Length", "v_Width", "v_Vel", "v_Acc")

# --- highD (https://www.highd-dataset.com/format) ------------------------------
# NN_tracks.csv: 25 Hz, metres, image axes (x along the road, y down the image);
# x, y are the top-left corner of the bounding box; width is the extent along x
# (the vehicle's length), height the extent along y (its width).
HIGHD_TRACKS_COLUMNS = (
    "frame", "id", "x", "y", "width", "height",
    "xVelocity", "yVelocity", "xAcceleration", "yAcceleration",
    "frontSightDistance", "backSightDistance", "dhw", "thw", "ttc",
    "precedingXVelocity", "precedingId", "followingId",
    "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
    "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId",
)
HIGHD_TRACKS_META_COLUMNS = (
    "id", "width", "height", "initialFrame", "finalFrame", "numFrames", "class",
    "drivingDirection", "traveledDistance", "minXVelocity", "maxXVelocity",
    "meanXVelocity", "minDHW", "minTHW", "minTTC", "numLaneChanges",
)
HIGHD_RECORDING_META_COLUMNS = (
    "id", "frameRate", "locationId", "speedLimit", "month", "weekDay", "startTime",
    "duration", "totalDrivenDistance", "totalDrivenTime", "numVehicles", "numCars",
    "numTrucks", "upperLaneMarkings", "lowerLaneMarkings",
)
HIGHD_DIRECTION_LEFTWARD = 1   # upper half of the image, moving toward -x
HIGHD_DIRECTION_RIGHTWARD = 2  # lower half of the image, moving toward +x
HIGHD_CLASSES = {"Car": 2, "Truck": 3}  # to NGSIM v_Class codes (1 motorcycle, 2 auto, 3 truck)

# --- Published preprocessed .mat sets (CS-LSTM, STDAN/HLTP) ---------------------
# ``traj`` rows as written by CS-LSTM's preprocess_data.m (nachiket92/conv-social-pooling),
# in column order: feet, 1-based lateral (keep, left, right) and longitudinal
# (normal, brake) classes, grid cells holding neighbour Vehicle_IDs (0 = empty),
# cell g = lane * 13 + row (see hltp.data.batch).
MAT_GRID_NAMES = tuple(f"grid{g}" for g in range(GRID_CELLS))
MAT_CSLSTM_COLUMNS = ("ds", "veh", "frame", "x", "y", "lane", "lat", "lon") + MAT_GRID_NAMES  # 47
# The 50-column variant of STDAN's preprocess_data_.m (xbchen82/stdan), in which
# HLTP, MoCAD and highD sets circulate: velocity (ft/s), acceleration (ft/s^2)
# and class after the position, and a 3-class ``lon`` (normal, brake, accelerate).
MAT_STDAN_COLUMNS = (
    "ds", "veh", "frame", "x", "y", "v", "a", "lane", "v_class", "lat", "lon",
) + MAT_GRID_NAMES  # 50
# ``tracks`` cell {ds, veh}: a (rows, n) matrix, one column per frame, rows named here.
MAT_CSLSTM_TRACK_ROWS = ("frame", "x", "y")
MAT_STDAN_TRACK_ROWS = ("frame", "x", "y", "v", "a", "lane", "v_class", "lat", "lon")

# --- Canonical schema -----------------------------------------------------------
TRACK_DTYPES = {
    "recording": np.int32, "vehicle": np.int64, "frame": np.int64,
    "x": np.float64, "y": np.float64, "v": np.float64, "a": np.float64,
    "lane": np.int16, "length": np.float64, "width": np.float64, "v_class": np.int16,
}
UNKNOWN_INT = -1  # lane / v_class unknown


@dataclass
class Tracks:
    """Columnar trajectories, one row per vehicle per 10 Hz frame (see module doc)."""

    recording: np.ndarray  # (N,) int32 index into ``recordings``
    vehicle: np.ndarray    # (N,) int64 vehicle id, unique within a recording
    frame: np.ndarray      # (N,) int64 10 Hz frame number
    x: np.ndarray          # (N,) float64 lateral position, m
    y: np.ndarray          # (N,) float64 longitudinal position, m
    v: np.ndarray          # (N,) float64 speed, m/s
    a: np.ndarray          # (N,) float64 longitudinal acceleration, m/s^2 (NaN unknown)
    lane: np.ndarray       # (N,) int16 lane, 1 = leftmost (-1 unknown)
    length: np.ndarray     # (N,) float64 vehicle length, m (NaN unknown)
    width: np.ndarray      # (N,) float64 vehicle width, m (NaN unknown)
    v_class: np.ndarray    # (N,) int16 vehicle class (-1 unknown)
    recordings: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = len(self.recording)
        for name, dtype in TRACK_DTYPES.items():
            arr = np.ascontiguousarray(getattr(self, name), dtype=dtype)
            if arr.shape != (n,):
                raise ValueError(f"Tracks.{name} has shape {arr.shape}, expected ({n},)")
            setattr(self, name, arr)

    def __len__(self) -> int:
        return len(self.recording)

    @classmethod
    def empty(cls) -> Tracks:
        return cls(**{k: np.zeros(0, d) for k, d in TRACK_DTYPES.items()})

    def columns(self) -> dict[str, np.ndarray]:
        """The per-row arrays by name."""
        return {k: getattr(self, k) for k in TRACK_DTYPES}

    def take(self, index: np.ndarray) -> Tracks:
        """The rows at ``index`` (a boolean mask or integer indices), same recordings."""
        return Tracks(**{k: v[index] for k, v in self.columns().items()},
                      recordings=list(self.recordings))

    def sort(self) -> Tracks:
        """Rows sorted by (recording, vehicle, frame)."""
        order = np.lexsort((self.frame, self.vehicle, self.recording))
        return self.take(order)

    @staticmethod
    def concat(parts: list[Tracks]) -> Tracks:
        """Stack tracks from several files; recording indices are renumbered, names kept."""
        if not parts:
            return Tracks.empty()
        names: list[str] = []
        cols: dict[str, list[np.ndarray]] = {k: [] for k in TRACK_DTYPES}
        for p in parts:
            offset = len(names)
            names.extend(p.recordings)
            for k in TRACK_DTYPES:
                cols[k].append(p.recording + offset if k == "recording" else getattr(p, k))
        return Tracks(**{k: np.concatenate(v) for k, v in cols.items()}, recordings=names)


@dataclass
class ReadReport:
    """What a read did: rows read and rows rejected per file, by reason."""

    rows_read: dict[str, int] = field(default_factory=dict)          # file -> raw rows
    rejected: dict[str, dict[str, int]] = field(default_factory=dict)  # file -> reason -> rows
    notes: list[str] = field(default_factory=list)                    # e.g. "resampled 25 Hz"

    @property
    def total_read(self) -> int:
        return sum(self.rows_read.values())

    @property
    def total_rejected(self) -> int:
        return sum(sum(r.values()) for r in self.rejected.values())

    def reject(self, file: str, reason: str, count: int) -> None:
        """Count ``count`` rows of ``file`` dropped for ``reason`` (zero counts are ignored)."""
        if count:
            by_reason = self.rejected.setdefault(file, {})
            by_reason[reason] = by_reason.get(reason, 0) + int(count)

    def merge(self, other: ReadReport) -> None:
        self.rows_read.update(other.rows_read)
        for f, reasons in other.rejected.items():
            for reason, n in reasons.items():
                self.reject(f, reason, n)
        self.notes.extend(other.notes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class PresetSamples:
    """The sample rows of a published CS-LSTM/STDAN ``traj`` matrix, 0-based labels.

    ``recording`` indexes the same ``Tracks.recordings`` list as the tracks read
    with it; ``grid[i, g]`` is the Vehicle_ID in grid cell ``g`` (0 = empty).
    """

    recording: np.ndarray  # (n,) int32
    vehicle: np.ndarray    # (n,) int64
    frame: np.ndarray      # (n,) int64
    lat: np.ndarray        # (n,) int64, 0 keep, 1 left, 2 right
    lon: np.ndarray        # (n,) int64, 0 normal, 1 brake, 2 accelerate
    grid: np.ndarray       # (n, 39) int64 neighbour vehicle ids, 0 = empty
    n_lon: int = 2         # 2 (CS-LSTM) or 3 (STDAN/HLTP 50-column variant)

    def __len__(self) -> int:
        return len(self.vehicle)


@dataclass
class ReadResult:
    """What every reader returns."""

    tracks: Tracks
    report: ReadReport
    preset: PresetSamples | None = None

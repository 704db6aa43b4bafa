"""The simulated fleet and its lane view: vehicles sorted by (lane, position).

:class:`Fleet` holds one array element per vehicle on the road (SI units).
:func:`lane_view` sorts every vehicle's *entry* by (lane, position) once per
step, so that leaders, followers and the IDM acceleration behind each leader
are numpy passes over all vehicles at once (:class:`LaneView`); neighbours in
another lane are found by ``np.searchsorted`` on :attr:`LaneView.key`
(:func:`lane_key`, :func:`entry_in_lane`).

Entries. Every vehicle has one in its ``lane``; a lane changer in the first
half of its move has a second ("shadow") entry in ``lane_from``, so it keeps
following its old leader and old-lane followers keep seeing it. The end of
the acceleration lane is a standing obstacle: index ``n`` of the extended
per-vehicle arrays (``y``, ``v``, ``length``), present (unused, in lane 0, far
away) without a ramp too, so the sorted arrays are never empty and ``n`` is a
safe filler index.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hltp.data.simulate.drivers import idm_acceleration
from hltp.data.schema import FT

LANE_WIDTH_M = 12 * FT
KEY_STRIDE = 1e6       # sort key = lane * stride + position; roads are far shorter
FAR_AWAY_M = 1e12      # where the obstacle sits without a ramp (finite: no inf - inf)


@dataclass
class Fleet:
    """The vehicles on the road, one array element each (SI units)."""

    vid: np.ndarray        # int64 Vehicle_ID
    y: np.ndarray          # front-bumper position along the road, m
    v: np.ndarray          # speed, m/s
    lane: np.ndarray       # int lane the driver follows in (target lane while changing)
    lane_from: np.ndarray  # int lane being left (0 = not changing)
    lc_time: np.ndarray    # s since the lane change began
    lc_dur: np.ndarray     # s the lane change takes
    cooldown: np.ndarray   # s until the next lane change may begin
    wander: np.ndarray     # lateral offset from the lane centre, m
    acc_error: np.ndarray  # the driver's acceleration error, m/s^2 (0 without acc_noise_mps2)
    noise: np.ndarray      # (n, 2) measurement noise (x, y), m
    drift: np.ndarray      # (n, 2) the tracking drift's two AR(1) stages, in stage 1's std
    v0: np.ndarray         # IDM desired speed, m/s
    v_cap: np.ndarray      # the road's speed cap where it is, m/s (inf: none); set once per step, read by every IDM call
    T: np.ndarray          # IDM time gap, s
    a_max: np.ndarray      # IDM maximum acceleration, m/s^2
    b: np.ndarray          # IDM comfortable deceleration, m/s^2
    s0: np.ndarray         # IDM jam gap, m
    politeness: np.ndarray  # MOBIL politeness
    length: np.ndarray     # m

    def __len__(self) -> int:
        return len(self.vid)

    def take(self, idx: np.ndarray) -> Fleet:
        return Fleet(**{f.name: getattr(self, f.name)[idx] for f in dataclasses.fields(self)})

    def extend(self, other: Fleet) -> Fleet:
        return Fleet(**{f.name: np.concatenate([getattr(self, f.name), getattr(other, f.name)])
                        for f in dataclasses.fields(self)})


def lane_centre_m(lane):
    """Lateral position (m from the left road edge) of a lane's centre line."""
    return (np.asarray(lane) - 0.5) * LANE_WIDTH_M


def lane_key(lane, y):
    """The sort key of a position ``y`` (m) in ``lane``: entries sort by (lane, y)."""
    return lane * KEY_STRIDE + y


def fleet_idm(fleet: Fleet, i, gap, v_lead, time_gap=None):
    """IDM acceleration of vehicles ``i`` behind leaders at ``gap`` driving ``v_lead``."""
    T = fleet.T[i] if time_gap is None else time_gap
    return idm_acceleration(fleet.v[i], gap, fleet.v[i] - v_lead, v0=np.minimum(fleet.v0[i], fleet.v_cap[i]), T=T,
                            a_max=fleet.a_max[i], b=fleet.b[i], s0=fleet.s0[i])


@dataclass
class LaneView:
    """Entries sorted by (lane, position); per-entry arrays have one element per entry.

    ``y_ext``, ``v_ext``, ``len_ext`` are the fleet's arrays with the obstacle
    appended at index ``n``.
    """

    key: np.ndarray     # sorted lane_key of each entry
    veh: np.ndarray     # vehicle index (n = the obstacle)
    lane: np.ndarray    # the entry's lane
    lead: np.ndarray    # leader's vehicle index, -1 none
    gap: np.ndarray     # bumper-to-bumper gap to the leader, m (inf none)
    v_lead: np.ndarray  # leader's speed, m/s (0 none)
    acc: np.ndarray     # IDM acceleration behind the leader (inf for the obstacle)
    rank: np.ndarray    # (entries,) sorted position of each unsorted entry; rank[i] = main entry of i
    y_ext: np.ndarray   # (n + 1,)
    v_ext: np.ndarray   # (n + 1,)
    len_ext: np.ndarray  # (n + 1,)


def entry_in_lane(view: LaneView, rank, lane):
    """``(exists, safe_rank)``: whether sorted entry ``rank`` exists and lies in ``lane``."""
    m = len(view.key)  # never 0: the obstacle always has an entry
    safe = np.clip(rank, 0, m - 1)
    return (rank >= 0) & (rank < m) & (view.lane[safe] == lane), safe


def lane_view(fleet: Fleet, obstacle_lane: int, obstacle_y: float) -> LaneView:
    """Sort the fleet's entries (see the module docstring) and find each entry's leader.

    ``obstacle_lane`` is the acceleration lane (0 without a ramp) and
    ``obstacle_y`` its end (m).
    """
    f, n = fleet, len(fleet)
    shadow = np.flatnonzero((f.lane_from > 0) & (f.lc_time < 0.5 * f.lc_dur))
    veh = np.concatenate([np.arange(n), shadow, [n]])
    lane = np.concatenate([f.lane, f.lane_from[shadow], [obstacle_lane]])
    y_ext = np.append(f.y, obstacle_y)
    v_ext = np.append(f.v, 0.0)
    len_ext = np.append(f.length, 0.0)
    is_shadow = (np.arange(len(veh)) >= n) & (veh < n)  # second entries of lane changers
    key = lane_key(lane, y_ext[veh])
    order = np.argsort(key, kind="stable")
    key, veh, lane = key[order], veh[order], lane[order]
    has_lead = np.append(lane[1:] == lane[:-1], False)
    lead = np.where(has_lead, np.append(veh[1:], -1), -1)
    gap = np.where(has_lead, y_ext[lead] - len_ext[lead] - y_ext[veh], np.inf)
    v_lead = np.where(has_lead, v_ext[lead], 0.0)
    real = veh < n
    acc = np.full(len(order), np.inf)
    # No time gap is kept to the end of the acceleration lane: it is a wall, not a car.
    time_gap = np.where(lead[real] == n, 0.0, f.T[veh[real]])
    acc[real] = fleet_idm(f, veh[real], gap[real], v_lead[real], time_gap)
    # A driver already merging off the ramp ignores its end (the lane tapers): else a
    # standing merger, whose sideways move slows with its speed, could never finish.
    acc[is_shadow[order] & (lead == n)] = np.inf
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return LaneView(key=key, veh=veh, lane=lane, lead=lead, gap=gap, v_lead=v_lead, acc=acc,
                    rank=rank, y_ext=y_ext, v_ext=v_ext, len_ext=len_ext)

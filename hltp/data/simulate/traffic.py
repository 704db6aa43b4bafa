"""``hltp simulate``: a multi-lane highway with an on-ramp, the built-in default dataset.

Scenario. A straight road of ``lanes`` mainline lanes (lane 1 leftmost, 12-ft
wide, centres at ``(lane - 0.5) * 12`` ft as in NGSIM) and, on the right, an
acceleration lane (the highest lane id, like NGSIM's on-ramp lanes) that joins
at ``ramp_start_m`` and ends at ``ramp_end_m``; its end is a standing virtual
obstacle, so ramp drivers must merge left before it, stopping if no gap opens.
Vehicles enter each lane at the upstream end (Bernoulli arrivals at a
demand that swells and ebbs over ``demand_period_s``) and leave downstream.

Drivers (see :mod:`hltp.data.simulate.drivers`). Longitudinal control is IDM;
lane choice is MOBIL with per-driver politeness, a small keep-right bias and a
strong bias off the acceleration lane; rightmost-lane drivers yield to ramp
drivers near the lane end when that needs only mild braking. Drivers differ in
desired speed, time gap, acceleration, braking and politeness; cars and trucks
differ in size and ability. A lane change is a minimum-jerk lateral motion of
3-5 s (slower below 29 km/h, in proportion to the speed, so nobody slides
sideways in a jam): during its first half the driver is in both lanes (it keeps
following its old leader and old-lane followers keep seeing it); afterwards
only in the new lane. Lateral lane-keeping wander and NGSIM-like position noise
(AR(1), a few tenths of a foot, ~0.5 s correlation) make the tracks look measured;
``track_drift_ft`` adds a smooth longitudinal tracking error (two AR(1) stages in
series: errors that wander over seconds but barely move the 10 Hz acceleration, as
video tracking's do), off by default.

Numerics: 10 Hz ballistic update (Treiber & Kanagaraj's "ballistic" scheme,
speed clamped at zero); every step is vectorised over vehicles (a sort by
(lane, position) finds leaders and followers, :mod:`hltp.data.simulate.lanes`),
so ten minutes of five-lane traffic take seconds. The scenario and drivers are configured in
:mod:`hltp.data.simulate.config`; :mod:`hltp.data.simulate.output` writes the NGSIM file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from hltp.data.simulate.drivers import mobil_decision
from hltp.data.schema import FRAME_PERIOD_S, FT
from hltp.data.simulate.config import SimulationConfig, draw_drivers
from hltp.data.simulate.lanes import (FAR_AWAY_M, LANE_WIDTH_M, Fleet, LaneView, entry_in_lane,
                                      fleet_idm, lane_centre_m, lane_key, lane_view)

MAX_DECEL = 9.0         # m/s^2, physical braking limit (MOBIL paper: ~9 m/s^2)
LC_FULL_SPEED = 8.0     # m/s (29 km/h); slower drivers move sideways proportionally slower
YIELD_CANDIDATES = 3    # rightmost-lane followers that may yield to one merging driver
MAX_QUEUE = 50          # vehicles waiting at one entry point; more demand is dropped


@dataclass
class SimulationResult:
    """Per-frame rows (true positions and the noise to add) and per-vehicle attributes."""

    vid: np.ndarray        # (N,) int64
    frame: np.ndarray      # (N,) int64, 0-based written frame
    x: np.ndarray          # (N,) lateral centre, m (true)
    y: np.ndarray          # (N,) front position, m (true)
    v: np.ndarray          # (N,) m/s
    a: np.ndarray          # (N,) m/s^2 applied from this frame to the next
    lane: np.ndarray       # (N,) Lane_ID from the lateral position
    noise: np.ndarray      # (N, 2) measurement noise (x, y), m
    length: np.ndarray     # (V + 1,) m by vehicle id (index 0 unused)
    width: np.ndarray      # (V + 1,)
    v_class: np.ndarray    # (V + 1,) NGSIM class: 2 auto, 3 truck
    lane_changes: dict[str, int]
    config: SimulationConfig


class HighwaySimulator:
    """Steps a :class:`SimulationConfig` scenario at 10 Hz; :meth:`run` returns the rows."""

    def __init__(self, cfg: SimulationConfig):
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        # The tracking drift draws from its own stream: switching it on leaves the traffic as it was.
        self.drift_rng = np.random.default_rng([cfg.seed, 1])
        self.ramp_lane = cfg.lanes + 1 if cfg.ramp else 0
        self.dt = FRAME_PERIOD_S
        n_entry = cfg.lanes + (1 if cfg.ramp else 0)
        self.entry_lane = np.arange(1, n_entry + 1)
        self.entry_y = np.zeros(n_entry)
        self.entry_speed = np.full(n_entry, np.inf)
        self.entry_rate = np.full(n_entry, cfg.inflow_veh_h_lane / 3600.0)
        if cfg.ramp:
            self.entry_y[-1] = cfg.ramp_start_m
            self.entry_speed[-1] = cfg.ramp_entry_speed_kmh / 3.6
            self.entry_rate[-1] = cfg.ramp_inflow_veh_h / 3600.0
        self.pending = np.zeros(n_entry, dtype=np.int64)
        self.next_vid = 1
        self.phi_drift = np.exp(-self.dt / cfg.track_drift_tau_s)
        # In series, the second stage's std is sqrt((1 + phi^2) / (1 - phi^2)) times the first's.
        self.drift_std2 = np.sqrt((1 + self.phi_drift**2) / (1 - self.phi_drift**2))
        self.drift_scale = cfg.track_drift_ft * FT / self.drift_std2  # m per unit of stage 2
        self.fleet = self._new_fleet(draw_drivers(self.rng, cfg.drivers, 0), np.zeros(0), np.zeros(0),
                                     np.zeros(0, dtype=np.int64))
        self.sizes = {"length": [np.zeros(1)], "width": [np.zeros(1)], "v_class": [np.zeros(1, int)]}
        self.lane_changes = {"left": 0, "right": 0}
        self.phi_wander = np.exp(-self.dt / cfg.wander_tau_s)
        self.phi_noise = np.exp(-self.dt / cfg.noise_tau_s)
        self.phi_acc = np.exp(-self.dt / cfg.acc_noise_tau_s)

    def _new_fleet(self, drivers, y, v, lane) -> Fleet:
        n = len(y)
        cfg = self.cfg
        return Fleet(
            vid=np.arange(self.next_vid, self.next_vid + n, dtype=np.int64),
            y=y, v=v, lane=lane, lane_from=np.zeros(n, dtype=np.int64), lc_time=np.zeros(n),
            lc_dur=np.zeros(n), cooldown=np.zeros(n),
            wander=self.rng.standard_normal(n) * cfg.wander_ft * FT,
            acc_error=(self.rng.standard_normal(n) * cfg.acc_noise_mps2 if cfg.acc_noise_mps2 > 0
                       else np.zeros(n)),  # no draw at 0: recordings without it stay byte-identical
            noise=self.rng.standard_normal((n, 2)) * cfg.noise_ft * FT,
            # (stage 1, stage 2) of the drift in units of stage 1's std; no draw at 0
            drift=(self.drift_rng.standard_normal((n, 2)) * [1.0, self.drift_std2] if cfg.track_drift_ft > 0
                   else np.zeros((n, 2))),
            v_cap=self._speed_cap(y),
            **{k: drivers[k] for k in ("v0", "T", "a_max", "b", "s0", "politeness", "length")},
        )

    def _speed_cap(self, y) -> np.ndarray:
        """The desired-speed cap at positions ``y`` (m/s): the bottleneck's, inf elsewhere."""
        cfg = self.cfg
        inside = np.asarray(y) > cfg.road_length_m - cfg.bottleneck_length_m
        return np.where(inside & (cfg.bottleneck_speed_kmh > 0), cfg.bottleneck_speed_kmh / 3.6, np.inf)

    # --- one step ---------------------------------------------------------------------

    def _scene(self) -> LaneView:
        """This step's lane view (:mod:`hltp.data.simulate.lanes`)."""
        return lane_view(self.fleet, self.ramp_lane,
                         self.cfg.ramp_end_m if self.ramp_lane else FAR_AWAY_M)

    def _accelerations(self, s: LaneView) -> np.ndarray:
        n = len(self.fleet)
        acc = np.full(n, np.inf)
        real = s.veh < n
        np.minimum.at(acc, s.veh[real], s.acc[real])
        return np.clip(acc, -MAX_DECEL, None)

    def _yield_to_merging(self, s: LaneView, acc) -> None:
        """Rightmost-lane drivers open a gap for a ramp driver alongside near the lane end.

        For each ramp vehicle within ``merge_signal_m`` of the end, the nearest of
        its next ``YIELD_CANDIDATES`` followers in the rightmost lane that can do
        so braking at most ``yield_decel`` treats it as a leader; closer ones
        that cannot simply drive past (so a standing merger is let in, too).
        """
        f, cfg = self.fleet, self.cfg
        r = np.flatnonzero((f.lane == self.ramp_lane) & (f.lane_from == 0)
                           & (cfg.ramp_end_m - f.y < cfg.merge_signal_m))
        if not self.ramp_lane or not len(r):
            return
        pos = np.searchsorted(s.key, lane_key(cfg.lanes, f.y[r]))
        behind = pos[:, None] - np.arange(1, YIELD_CANDIDATES + 1)  # (R, K) entry ranks
        exists, safe = entry_in_lane(s, behind, cfg.lanes)
        fol = np.where(exists, s.veh[safe], 0)  # a clipped rank may land on the obstacle (index n)
        gap = f.y[r][:, None] - f.length[r][:, None] - f.y[fol]
        a_yield = fleet_idm(f, fol, gap, f.v[r][:, None])
        ok = exists & (gap > 0) & (a_yield > -cfg.yield_decel)
        first = np.argmax(ok, axis=1)
        rows = np.flatnonzero(ok.any(axis=1))
        np.minimum.at(acc, fol[rows, first[rows]], a_yield[rows, first[rows]])

    def _lane_change_decisions(self, s: LaneView, acc) -> None:
        """MOBIL for drivers due a check (ramp drivers: every step), left and right lanes."""
        cfg, f, n = self.cfg, self.fleet, len(self.fleet)
        y_ext, v_ext, len_ext = s.y_ext, s.v_ext, s.len_ext
        on_ramp = f.lane == self.ramp_lane
        checks = self.rng.random(n) < self.dt / cfg.decision_interval_s
        cand = (f.lane_from == 0) & (f.cooldown <= 0) & (checks | on_ramp)
        best_margin = np.full(n, -np.inf)
        best_lane = np.zeros(n, dtype=np.int64)
        main = s.rank[:n]
        old_f = np.where(main > 0, main - 1, 0)
        # The end of the acceleration lane (vehicle n) is never a follower, even for a
        # driver already past it.
        has_old_f = (main > 0) & (s.lane[old_f] == f.lane) & (s.veh[old_f] < n)
        for d in (-1, 1):
            target = f.lane + d
            ok = cand & (target >= 1) & (target <= cfg.lanes)
            if d == 1:
                ok &= ~on_ramp
            c = np.flatnonzero(ok)
            if not len(c):
                continue
            pos = np.searchsorted(s.key, lane_key(target[c], f.y[c]))
            has_nl, nl_entry = entry_in_lane(s, pos, target[c])
            nl = np.where(has_nl, s.veh[nl_entry], n)
            gap_front = np.where(has_nl, y_ext[nl] - len_ext[nl] - f.y[c], np.inf)
            has_nf, nf_entry = entry_in_lane(s, pos - 1, target[c])
            nf = np.where(has_nf, s.veh[nf_entry], 0)
            gap_back = np.where(has_nf, f.y[c] - len_ext[c] - f.y[nf], np.inf)
            acc_new = fleet_idm(f, c, gap_front, np.where(has_nl, v_ext[nl], 0.0))
            a_n = np.where(has_nf, s.acc[nf_entry], 0.0)
            a_n_new = np.where(has_nf, fleet_idm(f, nf, gap_back, f.v[c]), 0.0)
            of = np.where(has_old_f[c], s.veh[old_f[c]], 0)
            lead_c = s.lead[main[c]]
            gap_o = np.where(lead_c >= 0, y_ext[lead_c] - len_ext[lead_c] - f.y[of], np.inf)
            a_o = np.where(has_old_f[c], s.acc[old_f[c]], 0.0)
            a_o_new = np.where(has_old_f[c], fleet_idm(f, of, gap_o, v_ext[lead_c]), 0.0)
            bias = np.where(on_ramp[c], -cfg.merge_bias, -d * cfg.keep_right_bias)
            change, margin = mobil_decision(
                acc[c], acc_new, a_n, a_n_new, a_o, a_o_new, politeness=f.politeness[c],
                threshold=cfg.mobil_threshold, b_safe=cfg.mobil_b_safe, bias=bias)
            change &= (gap_front > f.s0[c]) & (gap_back > 1.0)
            better = change & (margin > best_margin[c])
            best_margin[c[better]] = margin[better]
            best_lane[c[better]] = target[c][better]
        self._start_lane_changes(np.flatnonzero(best_lane > 0), best_lane)

    def _start_lane_changes(self, c, best_lane) -> None:
        """Begin the chosen changes, dropping the rear of two that would land too close."""
        if not len(c):
            return
        f = self.fleet
        target = best_lane[c]
        order = np.lexsort((f.y[c], target))
        c, target = c[order], target[order]
        length = f.length[c]
        room = np.append(f.y[c][1:] - length[1:] - f.y[c][:-1], np.inf)
        clash = np.append(target[1:] == target[:-1], False) & (room < f.s0[c] + f.v[c] * f.T[c])
        c, target = c[~clash], target[~clash]
        f.lane_from[c] = f.lane[c]
        f.lane[c] = target
        f.lc_time[c] = 0.0
        f.lc_dur[c] = self.rng.uniform(*self.cfg.lane_change_s, len(c))

    def _lateral(self) -> np.ndarray:
        """Advance lane changes; the lateral centre of every vehicle, m."""
        f, cfg = self.fleet, self.cfg
        n = len(f)
        f.wander = (self.phi_wander * f.wander
                    + np.sqrt(1 - self.phi_wander**2) * cfg.wander_ft * FT * self.rng.standard_normal(n))
        changing = f.lane_from > 0
        frac = np.where(changing, np.clip(f.lc_time / np.where(changing, f.lc_dur, 1.0), 0, 1), 1.0)
        shape = frac**3 * (10 - 15 * frac + 6 * frac**2)  # minimum-jerk profile, 0 -> 1
        start = np.where(changing, f.lane_from, f.lane)
        x = lane_centre_m(start) + (lane_centre_m(f.lane) - lane_centre_m(start)) * shape + f.wander
        # Below LC_FULL_SPEED the move slows in proportion, as steering geometry demands:
        # no sideways crabbing in a jam (heading stays under ~15 degrees).
        rate = np.clip(f.v / LC_FULL_SPEED, 0.0, 1.0)
        f.lc_time = np.where(changing, f.lc_time + self.dt * rate, 0.0)
        f.cooldown = f.cooldown - self.dt
        done = changing & (f.lc_time >= f.lc_dur)
        if done.any():
            self.lane_changes["left"] += int(np.sum(f.lane[done] < f.lane_from[done]))
            self.lane_changes["right"] += int(np.sum(f.lane[done] > f.lane_from[done]))
            f.lane_from[done] = 0
            f.cooldown[done] = cfg.lane_change_cooldown_s
        return x

    def _insert(self, s: LaneView, t: float) -> None:
        """Let queued vehicles in at each lane's entry point when there is room."""
        cfg, y_ext, v_ext, len_ext = self.cfg, s.y_ext, s.v_ext, s.len_ext
        demand = self.entry_rate * (1 + cfg.demand_swing * np.sin(2 * np.pi * t / cfg.demand_period_s))
        self.pending += self.rng.random(len(self.pending)) < demand * self.dt
        np.minimum(self.pending, MAX_QUEUE, out=self.pending)
        lanes = np.flatnonzero(self.pending > 0)
        if not len(lanes):
            return
        drivers = draw_drivers(self.rng, cfg.drivers, len(lanes))
        pos = np.searchsorted(s.key, lane_key(self.entry_lane[lanes], self.entry_y[lanes]))
        has_lead, lead = entry_in_lane(s, pos, self.entry_lane[lanes])
        lead = s.veh[lead]
        gap = np.where(has_lead, y_ext[lead] - len_ext[lead] - self.entry_y[lanes], np.inf)
        v_lead = np.where(has_lead, v_ext[lead], np.inf)
        v0, T, b, s0 = drivers["v0"], drivers["T"], drivers["b"], drivers["s0"]
        v = np.minimum(np.minimum(v0, self.entry_speed[lanes]), v_lead + 2.0)
        v_lead0 = np.where(np.isfinite(v_lead), v_lead, v)
        stop_room = np.maximum(v**2 - v_lead0**2, 0) / (2 * b)
        fits = gap >= s0 + v * T + stop_room
        # Else enter at the leader's speed if a car length more than the time gap is free.
        slow = np.minimum(v, v_lead0)
        v = np.where(fits, v, slow)
        fits |= gap >= s0 + slow * T + drivers["length"]
        if not fits.any():
            return
        lanes = lanes[fits]
        drivers = {k: d[fits] for k, d in drivers.items()}
        self._add(drivers, self.entry_y[lanes].copy(), v[fits], self.entry_lane[lanes])
        self.pending[lanes] -= 1

    def _add(self, drivers, y, v, lane) -> None:
        self.fleet = self.fleet.extend(self._new_fleet(drivers, y, v, lane))
        self.next_vid += len(y)
        for k in self.sizes:
            self.sizes[k].append(drivers[k])

    def place(self, y, v, lane, **params) -> np.ndarray:
        """Put vehicles on the road (front at ``y`` m, speed ``v`` m/s, ``lane``); their ids.

        Driver and vehicle parameters are drawn from the population unless given
        in ``params`` (any key of :func:`draw_drivers`, a scalar or one per vehicle).
        """
        y, v, lane = (np.atleast_1d(np.asarray(a, dtype=t)) for a, t in
                      ((y, float), (v, float), (lane, np.int64)))
        drivers = draw_drivers(self.rng, self.cfg.drivers, len(y))
        for k, value in params.items():
            if k not in drivers:
                raise KeyError(f"unknown driver parameter {k!r}; known: {', '.join(drivers)}")
            drivers[k] = np.broadcast_to(np.asarray(value, dtype=drivers[k].dtype), len(y)).copy()
        first = self.next_vid
        self._add(drivers, y, v, lane)
        return np.arange(first, self.next_vid)

    def run(self, progress: Callable[[int], None] | None = None) -> SimulationResult:
        """Simulate warm-up plus ``minutes``; ``progress(n)`` reports steps done, every 100."""
        cfg = self.cfg
        warm = int(round(cfg.warmup_s / self.dt))
        steps = warm + int(round(cfg.minutes * 60 / self.dt))
        rows = []
        for k in range(steps):
            if k == warm:
                self.lane_changes = {"left": 0, "right": 0}  # count recorded frames only
            s = self._scene()
            acc = self._accelerations(s)
            self._yield_to_merging(s, acc)
            x = self._lateral()
            f = self.fleet
            self._lane_change_decisions(s, acc)
            if cfg.acc_noise_mps2 > 0:  # decisions read the IDM; the driver applies it with error
                # ...but never drives into the end of the acceleration lane by it.
                wall = s.lead[s.rank[:len(f)]] == len(f)
                acc = np.maximum(acc + np.where(wall, np.minimum(f.acc_error, 0.0), f.acc_error), -MAX_DECEL)
                f.acc_error = (self.phi_acc * f.acc_error + np.sqrt(1 - self.phi_acc**2) * cfg.acc_noise_mps2
                               * self.rng.standard_normal(len(f)))
            v_new = f.v + acc * self.dt
            acc = np.where(v_new < 0, -f.v / self.dt, acc)  # stop exactly within the step
            if k >= warm:
                lane_id = np.clip(np.floor(x / LANE_WIDTH_M).astype(np.int64) + 1, 1,
                                  cfg.lanes + (1 if cfg.ramp else 0))
                noise = f.noise if cfg.track_drift_ft == 0 else f.noise + np.c_[np.zeros(len(f)),
                                                                                 self.drift_scale * f.drift[:, 1]]
                rows.append((f.vid, np.full(len(f), k - warm), x, f.y, f.v, acc, lane_id, noise))
            f.y = f.y + f.v * self.dt + 0.5 * acc * self.dt**2
            f.v = np.maximum(v_new, 0.0)
            f.v_cap = self._speed_cap(f.y)
            f.noise = (self.phi_noise * f.noise + np.sqrt(1 - self.phi_noise**2) * cfg.noise_ft * FT
                       * self.rng.standard_normal(f.noise.shape))
            if cfg.track_drift_ft > 0:
                one, two = f.drift[:, 0], f.drift[:, 1]
                r = np.sqrt(1 - self.phi_drift**2)
                f.drift = np.c_[self.phi_drift * one + r * self.drift_rng.standard_normal(len(f)),
                                self.phi_drift * two + r * one]
            gone = f.y > cfg.road_length_m
            if gone.any():
                self.fleet = f.take(~gone)
            self._insert(self._scene(), k * self.dt)
            if progress is not None and ((k + 1) % 100 == 0 or k + 1 == steps):
                progress((k + 1) - 100 * (k // 100))
        if rows:
            vid, frame, x, y, v, a, lane, noise = (np.concatenate(c) for c in zip(*rows))
        else:
            vid, frame, x, y, v, a, lane, noise = [np.zeros(0)] * 8
        return SimulationResult(
            vid=vid.astype(np.int64), frame=frame.astype(np.int64), x=x, y=y, v=v, a=a,
            lane=lane.astype(np.int64), noise=noise.reshape(-1, 2),
            length=np.concatenate(self.sizes["length"]), width=np.concatenate(self.sizes["width"]),
            v_class=np.concatenate(self.sizes["v_class"]).astype(np.int64),
            lane_changes=dict(self.lane_changes), config=cfg)


def simulate(cfg: SimulationConfig, progress: Callable[[int], None] | None = None) -> SimulationResult:
    """Run the scenario of ``cfg`` (deterministic for a given config and seed)."""
    return HighwaySimulator(cfg).run(progress)


def total_steps(cfg: SimulationConfig) -> int:
    """Number of 10 Hz steps :func:`simulate` takes (for progress bars)."""
    return int(round(cfg.warmup_s / FRAME_PERIOD_S)) + int(round(cfg.minutes * 60 / FRAME_PERIOD_S))

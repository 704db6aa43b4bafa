"""The prepared cache: batch() against a slow per-sample reference, cache hits,
atomic writes (an exception and a real SIGKILL mid-write), the CLI."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from data_fixtures import ngsim_scene, write_ngsim_raw
from hltp.data import prepare as prepare_mod
from hltp.data.dataset import open_prepared
from hltp.data.maneuvers import LAT_NAMES, LON_NAMES
from hltp.data.prepare import PrepareConfig, prepare, prepare_tracks, run_config
from hltp.data.scene import VisualPoolingConfig
from hltp.data.schema import FT, Tracks
from hltp.data.splits import SplitConfig
from hltp.errors import UserError
from test_data_samples import make_tracks


def highway_scene(seed: int = 0) -> Tracks:
    """Two recordings of 3-lane traffic close enough to fill grids; lane changes,
    late starts (neighbours without a 3 s history), known and unknown accelerations."""
    rng = np.random.default_rng(seed)
    vehicles = []
    for rec in range(2):
        for k in range(12):
            first = int(rng.choice([0, 0, 0, 25, 60]))
            frames = np.arange(first, first + int(rng.integers(90, 170)))
            base = 4.0 if k == 5 else 33.0 if k == 6 else rng.uniform(17, 23)  # all speed bands
            speed = base + 1.5 * np.sin(frames / rng.uniform(8, 30))
            y = rng.uniform(0, 40) + np.cumsum(speed) * 0.1
            lane = np.full(len(frames), int(rng.integers(1, 4)))
            if k % 4 == 0:                                      # one lane change each
                lane[len(frames) // 2:] = np.clip(lane[0] + rng.choice([-1, 1]), 1, 3)
            x = (lane - 0.5) * 3.7 + rng.normal(0, 0.05, len(frames))
            a = np.gradient(speed, 0.1) if k % 2 else np.nan
            vehicles.append({"id": k + 1, "rec": rec, "frames": frames, "x": x, "y": y,
                             "v": speed, "a": a, "lane": lane})
    return make_tracks(vehicles)


def write_cache(tracks: Tracks, out: Path, cfg: PrepareConfig) -> None:
    prepare_tracks(tracks, None, out, cfg, key="test", inputs=[], config=run_config("csv", cfg))


# --- slow reference: one sample at a time, dictionaries and scalar math ---------

def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class Reference:
    def __init__(self, t: Tracks, cfg: PrepareConfig) -> None:
        self.t, self.cfg = t, cfg
        self.row = {(int(t.recording[r]), int(t.vehicle[r]), int(t.frame[r])): r for r in range(len(t))}

    def r(self, rec, veh, f):
        return self.row.get((rec, veh, f))

    def full_history(self, rec, veh, f) -> bool:
        return all(self.r(rec, veh, f - k) is not None for k in range(31))

    def accel(self, rec, veh, f) -> float:
        t, row = self.t, self.r(rec, veh, f)
        if not np.isnan(t.a[row]):
            return float(t.a[row])
        prev = self.r(rec, veh, f - 1)  # backward difference; forward at the track's first row
        if prev is not None:
            p, n = prev, row
        else:
            nxt = self.r(rec, veh, f + 1)
            p, n = row, (nxt if nxt is not None else row)
        steps = (n - p)
        return 0.0 if steps == 0 else float((t.v[n] - t.v[p]) / (0.1 * steps))

    def heading(self, rec, veh, f) -> float:
        t = self.t
        row = self.r(rec, veh, f)
        if self.r(rec, veh, f - 1) is not None and self.r(rec, veh, f - 2) is not None:
            a, b = self.r(rec, veh, f - 2), row
        else:
            ahead = [g for g in (f + 1, f + 2) if all(self.r(rec, veh, h) is not None for h in range(f, g + 1))]
            a, b = row, (self.r(rec, veh, ahead[-1]) if ahead else row)
        dx, dy = t.x[b] - t.x[a], t.y[b] - t.y[a]
        return 0.0 if math.hypot(dx, dy) < 0.1 else math.atan2(dx, dy)

    def weight(self, dx, dy, heading0, v0) -> float:
        p = self.cfg.pooling
        band = sum(v0 * 3.6 >= th for th in p.speed_thresholds_kmh[1:])
        bearing = abs(_wrap(math.atan2(dx, dy) - heading0))
        beyond = max(0.0, bearing - math.radians(p.central_half_angle_deg[band]))
        fade = min(1.0, max(0.0, 1 - beyond / math.radians(p.ramp_deg)))
        w = p.peripheral_weight[band]
        return w + (1 - w) * fade

    def sample(self, rec: int, veh: int, f: int, split_of) -> dict[str, np.ndarray]:
        t = self.t
        row0 = self.r(rec, veh, f)
        ref = np.array([t.x[row0], t.y[row0]])
        frames_h = [f - 30 + 2 * k for k in range(16)]
        out = {"hist": np.array([[t.x[self.r(rec, veh, g)], t.y[self.r(rec, veh, g)]] for g in frames_h]) - ref}
        fut, mask = np.zeros((25, 2)), np.zeros(25)
        for k in range(25):
            r = self.r(rec, veh, f + 2 * (k + 1))
            if r is not None:
                fut[k], mask[k] = [t.x[r] - ref[0], t.y[r] - ref[1]], 1
        out["fut"], out["fut_mask"] = fut, mask
        # Grid: every vehicle of this recording and frame, highest id last.
        grid = [None] * 39
        for (rr, other, ff), r in sorted(self.row.items()):
            if rr != rec or ff != f or other == veh or t.lane[row0] < 0 or t.lane[r] < 0:
                continue
            dl, dy = int(t.lane[r]) - int(t.lane[row0]), t.y[r] - t.y[row0]
            if abs(dl) <= 1 and abs(dy) < 90 * FT:
                grid[(dl + 1) * 13 + int(math.floor((dy + 90 * FT) / (15 * FT) + 0.5))] = other
        grid = [g if g is not None and self.full_history(rec, g, f) and split_of(rec, g) == split_of(rec, veh)
                else None for g in grid]
        out["nbr_mask"] = np.array([g is not None for g in grid])
        nbr_hist = np.zeros((39, 16, 2))
        visual, context, weight = np.zeros((40, 16, 4)), np.zeros((40, 16, 2)), np.zeros((40, 16))
        for k, g in enumerate(frames_h):
            r0 = self.r(rec, veh, g)
            v0, a0, h0 = t.v[r0], self.accel(rec, veh, g), self.heading(rec, veh, g)
            p0 = out["hist"][k]
            visual[0, k] = [p0[0], p0[1], v0, a0]
            context[0, k] = [v0, h0]
            weight[0, k] = 1
            for c, other in enumerate(grid):
                if other is None:
                    continue
                rn = self.r(rec, other, g)
                pn = np.array([t.x[rn], t.y[rn]]) - ref
                nbr_hist[c, k] = pn
                dx, dy = pn - p0
                visual[c + 1, k] = [dx, dy, t.v[rn] - v0, self.accel(rec, other, g) - a0]
                context[c + 1, k] = [t.v[rn] - v0, _wrap(self.heading(rec, other, g) - h0)]
                weight[c + 1, k] = self.weight(dx, dy, h0, v0)
        out.update(nbr_hist=nbr_hist, visual=visual, context=context, visual_weight=weight)
        return out


@pytest.fixture(scope="module")
def scene_cache(tmp_path_factory):
    tracks = highway_scene()
    cfg = PrepareConfig(splits=SplitConfig(percent=(50, 25, 25)),
                        pooling=VisualPoolingConfig(central_half_angle_deg=(50.0, 40.0, 25.0, 12.0)))
    out = tmp_path_factory.mktemp("prep") / "scene"
    write_cache(tracks, out, cfg)
    return tracks, cfg, out


def test_batch_matches_slow_reference(scene_cache):
    tracks, cfg, out = scene_cache
    data = open_prepared(out)
    veh_of = np.load(out / "tracks" / "vehicle.npy")
    rec_of = np.load(out / "tracks" / "recording.npy")
    frame_of = np.load(out / "tracks" / "frame.npy")
    from hltp.data.splits import assign_splits
    row_split = assign_splits(tracks.recording, tracks.vehicle, cfg.splits)
    split_of = lambda rec, veh: int(row_split[np.flatnonzero((tracks.recording == rec) & (tracks.vehicle == veh))[0]])  # noqa: E731
    ref = Reference(tracks, cfg)
    checked_nbrs = 0
    for name in ("train", "val", "test"):
        s = data.split(name)
        assert len(s) > 0
        idx = np.random.default_rng(1).choice(len(s), size=min(8, len(s)), replace=False)
        batch = s.batch(idx)
        assert batch.hist.shape == (len(idx), 16, 2) and batch.visual.shape == (len(idx), 40, 16, 4)
        for i, j in enumerate(idx):
            row = int(s.target_rows[j])
            want = ref.sample(int(rec_of[row]), int(veh_of[row]), int(frame_of[row]), split_of)
            for field in ("hist", "fut", "fut_mask", "nbr_hist", "visual", "context", "visual_weight"):
                np.testing.assert_allclose(getattr(batch, field)[i].numpy(), want[field], atol=2e-4,
                                           err_msg=f"{name}[{j}].{field}")
            np.testing.assert_array_equal(batch.nbr_mask[i].numpy(), want["nbr_mask"])
            assert bool(batch.agent_mask[i, 0]) and torch.equal(batch.agent_mask[i, 1:], batch.nbr_mask[i])
            checked_nbrs += int(want["nbr_mask"].sum())
    assert checked_nbrs >= 10  # the scene really exercises the grid


def test_batch_labels_and_counts_agree_with_manifest(scene_cache):
    _, _, out = scene_cache
    data = open_prepared(out)
    for name, counts in data.manifest["splits"].items():
        s = data.split(name)
        assert len(s) == counts["samples"]
        b = s.batch(np.arange(len(s)))
        assert np.bincount(b.lat.numpy(), minlength=3).tolist() == [counts["lat"][k] for k in LAT_NAMES]
        assert np.bincount(b.lon.numpy(), minlength=2).tolist() == [counts["lon"][k] for k in LON_NAMES[:2]]
    assert data.manifest["hist_steps"] == 16 and data.manifest["fut_steps"] == 25


def test_a_manifest_with_the_old_length_names_still_loads(scene_cache, tmp_path):
    """Caches prepared before the *_steps rename say hist_len/fut_len (hltp.data.cache.current_manifest)."""
    import json
    import shutil

    _, _, out = scene_cache
    old = tmp_path / "old"
    shutil.copytree(out, old)
    manifest = json.loads((old / "manifest.json").read_text())
    manifest["hist_len"], manifest["fut_len"] = manifest.pop("hist_steps"), manifest.pop("fut_steps")
    samples = manifest["config"]["samples"]
    samples["hist_len"], samples["fut_len"] = samples.pop("hist_steps"), samples.pop("fut_steps")
    (old / "manifest.json").write_text(json.dumps(manifest))
    data, new = open_prepared(old), open_prepared(out)
    assert (data.hist_steps, data.fut_steps) == (new.hist_steps, new.fut_steps) == (16, 25)
    assert data.manifest["config"] == new.manifest["config"]
    batch, want = data.split("train").batch(np.arange(4)), new.split("train").batch(np.arange(4))
    assert batch.hist_steps == 16 and torch.equal(batch.fut, want.fut)


def test_sample_set_pickles_by_path(scene_cache):
    import pickle

    _, _, out = scene_cache
    s = open_prepared(out).split("train")
    blob = pickle.dumps(s)
    assert len(blob) < 2000                                  # no arrays copied
    again = pickle.loads(blob)
    assert torch.equal(again.batch(np.arange(5)).visual, s.batch(np.arange(5)).visual)


def test_partial_futures_are_masked(tmp_path):
    frames = np.arange(0, 70)
    t = make_tracks([{"id": 1, "frames": frames, "x": 0.0, "y": frames * 1.0, "lane": 1}])
    cfg = PrepareConfig(splits=SplitConfig(percent=(100, 0, 0)))
    cfg.samples.require_full_future = False
    write_cache(t, tmp_path / "p", cfg)
    s = open_prepared(tmp_path / "p").split("train")
    b = s.batch(np.arange(len(s)))
    assert len(s) == 67 - 30 + 1                              # frames 30..67: t+0.2 s exists
    assert b.fut_mask.sum(1).tolist() == [min(25, (69 - f) // 2) for f in range(30, 68)]
    assert float(b.fut[b.fut_mask == 0].abs().sum()) == 0.0
    np.testing.assert_allclose(b.fut[-1, 0].numpy(), [0.0, 2.0], atol=1e-5)


# --- cache: hits, misses, atomicity --------------------------------------------

@pytest.fixture
def ngsim_file(tmp_path) -> Path:
    return write_ngsim_raw(tmp_path / "trajectories-test.txt", ngsim_scene(n_vehicles=4, n_frames=120))


def test_cache_hit_skips_reading_and_config_change_rebuilds(tmp_path, ngsim_file, monkeypatch):
    out = tmp_path / "prep"
    first = prepare("ngsim", [ngsim_file], out, PrepareConfig(), progress=False)
    assert not first.cache_hit and first.manifest["splits"]["train"]["samples"] > 0
    assert first.manifest["inputs"][0]["sha256"] and first.manifest["config"]["input_format"] == "ngsim"

    def no_read(*a, **k):
        raise AssertionError("a cache hit must not read the inputs")

    monkeypatch.setattr(prepare_mod, "read_inputs", no_read)
    moved = tmp_path / "elsewhere.txt"
    moved.write_bytes(ngsim_file.read_bytes())                  # same content, other path
    logs: list[str] = []
    hit = prepare("ngsim", [moved], out, PrepareConfig(), progress=False, log=logs.append)
    assert hit.cache_hit and hit.manifest["hash"] == first.manifest["hash"] and "cache hit" in logs[0]
    monkeypatch.undo()
    cfg3 = PrepareConfig()
    cfg3.maneuvers.three_class_lon = True
    third = prepare("ngsim", [ngsim_file], out, cfg3, progress=False)
    assert not third.cache_hit and third.manifest["hash"] != first.manifest["hash"]
    assert open_prepared(out).manifest["n_lon"] == 3
    with open(ngsim_file, "a") as f:
        f.write(f"99 {' '.join(['1'] * 17)}\n")                 # content changed
    assert prepare("ngsim", [ngsim_file], out, cfg3, progress=False).manifest["hash"] != third.manifest["hash"]


def test_interrupted_write_leaves_no_cache_and_keeps_the_old_one(tmp_path, ngsim_file, monkeypatch):
    out = tmp_path / "prep"
    real = prepare_mod.write_prepared

    def crash(*a, **k):
        real(*a, **k)                                          # every array on disk...
        raise KeyboardInterrupt                                # ...then the user hits Ctrl-C

    monkeypatch.setattr(prepare_mod, "write_prepared", crash)
    with pytest.raises(KeyboardInterrupt):
        prepare("ngsim", [ngsim_file], out, PrepareConfig(), progress=False)
    assert not out.exists() and list(tmp_path.glob(".prep*")) == []
    monkeypatch.undo()
    good = prepare("ngsim", [ngsim_file], out, PrepareConfig(), progress=False)
    monkeypatch.setattr(prepare_mod, "write_prepared", crash)
    cfg = PrepareConfig()
    cfg.maneuvers.brake_ratio = 0.7
    with pytest.raises(KeyboardInterrupt):
        prepare("ngsim", [ngsim_file], out, cfg, progress=False)
    assert open_prepared(out).manifest["hash"] == good.manifest["hash"]   # old cache intact


KILL_SCRIPT = """
import sys, time
from hltp.data import prepare as p
real = p.atomic_write_json
def slow(path, obj):
    open(sys.argv[3], "w").close()      # signal: all arrays written, manifest next
    time.sleep(60)
    real(path, obj)
p.atomic_write_json = slow
p.prepare("ngsim", [sys.argv[1]], sys.argv[2], p.PrepareConfig(), progress=False)
"""


def test_sigkill_mid_write_never_leaves_a_complete_looking_cache(tmp_path, ngsim_file):
    out, flag = tmp_path / "prep", tmp_path / "flag"
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(ngsim_file), str(out), str(flag)])
    try:
        deadline = time.time() + 60
        while not flag.exists() and proc.poll() is None and time.time() < deadline:
            time.sleep(0.05)
        assert flag.exists(), "the child never reached the manifest write"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not out.exists()
    (stale,) = tmp_path.glob(".prep.tmp-*")
    assert (stale / "test" / "lon.npy").exists() and not (stale / "manifest.json").exists()
    with pytest.raises(UserError, match="no manifest"):
        open_prepared(stale)
    result = prepare("ngsim", [ngsim_file], out, PrepareConfig(), progress=False)
    assert not result.cache_hit and open_prepared(out).split("train") is not None
    assert list(tmp_path.glob(".prep.tmp-*")) == []            # the stale folder was cleaned


def test_open_prepared_errors(tmp_path):
    with pytest.raises(UserError, match="not found"):
        open_prepared(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="no manifest"):
        open_prepared(tmp_path / "empty")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "manifest.json").write_text("{not json")
    with pytest.raises(UserError, match="corrupt"):
        open_prepared(tmp_path / "bad")


def test_stale_temp_folder_of_a_live_run_is_left_alone(tmp_path):
    from hltp.data.cache import atomic_directory

    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        mine = tmp_path / f".prep.tmp-{live.pid}-abcd1234"
        dead = tmp_path / ".prep.tmp-999999999-abcd1234"
        mine.mkdir()
        dead.mkdir()
        with atomic_directory(tmp_path / "prep") as tmp:
            (tmp / "manifest.json").write_text("{}")
        assert mine.exists() and not dead.exists() and (tmp_path / "prep" / "manifest.json").exists()
    finally:
        live.kill()
        live.wait()

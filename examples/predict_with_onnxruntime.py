"""Predict from an NGSIM trajectory file with an exported HLTP++ tracks graph.

Needs only numpy, pandas and onnxruntime: no hltp, fasnn or torch. Export the
graph once where hltp is installed, then run this anywhere::

    hltp-export onnx RUN --out model.onnx --inputs tracks
    python examples/predict_with_onnxruntime.py model.onnx trajectories-0750am-0805am.txt --vehicles 3

The file is NGSIM's raw format: 18 whitespace-separated columns, no header,
feet and 10 Hz frames (``hltp simulate`` writes the same). For each of the
first N vehicles (by id) with a full history, the script takes its last frame
whose whole history window exists (the graph's ``history_steps`` at its
``sample_rate_hz``, read from the file's metadata), gives the graph the target's
positions and those of every other vehicle seen over that window (with their
lane relative to the target's; the graph keeps those within +-90 ft and one
lane, as the model was trained), and prints the most likely maneuver and its
trajectory in metres.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import onnxruntime as ort
import pandas as pd

FT = 0.3048          # metres per foot
FRAME_HZ = 10.0      # NGSIM frames per second
NGSIM_COLUMNS = ("Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y",
                 "Global_X", "Global_Y", "v_Length", "v_Width", "v_Class", "v_Vel", "v_Acc",
                 "Lane_ID", "Preceding", "Following", "Space_Headway", "Time_Headway")


def read_ngsim(path: str) -> pd.DataFrame:
    """vehicle, frame, x (lateral, m), y (longitudinal, m), lane of an 18-column raw file."""
    raw = pd.read_csv(path, sep=r"\s+", header=None, names=list(NGSIM_COLUMNS), engine="c")
    return pd.DataFrame({"vehicle": raw["Vehicle_ID"].astype(np.int64),
                         "frame": raw["Frame_ID"].astype(np.int64),
                         "x": raw["Local_X"] * FT, "y": raw["Local_Y"] * FT,
                         "lane": raw["Lane_ID"].astype(np.int64)})


def scenes(tracks: pd.DataFrame, hist_steps: int, frames_per_step: int, vehicles: int) -> list[dict]:
    """Up to ``vehicles`` scenes: a target at its last frame with a full history window,
    and every other vehicle seen over the whole window."""
    offsets = frames_per_step * (np.arange(hist_steps) - (hist_steps - 1))     # (T,) frames back
    by_key = tracks.set_index(["vehicle", "frame"]).sort_index()
    out = []
    for vehicle, own in tracks.groupby("vehicle", sort=True):
        frames = set(own["frame"])
        now = next((f for f in sorted(frames, reverse=True) if all(f + o in frames for o in offsets)), None)
        if now is None:
            continue
        others = tracks.loc[(tracks["frame"] == now) & (tracks["vehicle"] != vehicle), "vehicle"]
        ids = np.sort(others.to_numpy())     # by vehicle id: in a shared grid cell the last wins
        keys = pd.MultiIndex.from_product([[vehicle, *ids], now + offsets])
        window = by_key.reindex(keys)[["x", "y"]].to_numpy().reshape(1 + len(ids), hist_steps, 2)
        full = ~np.isnan(window).any(axis=(1, 2))                              # (1 + N,)
        lanes = by_key.reindex(pd.MultiIndex.from_product([[vehicle, *ids], [now]]))["lane"].to_numpy()
        out.append({"vehicle": int(vehicle), "frame": int(now), "target": window[0],
                    "neighbours": np.nan_to_num(window[1:][full[1:]]),
                    "lanes": (lanes[1:][full[1:]] - lanes[0]).astype(np.int64)})
        if len(out) == vehicles:
            break
    return out


def graph_inputs(batch: list[dict]) -> dict[str, np.ndarray]:
    """The tracks graph's inputs for a list of scenes, neighbour slots padded to the largest."""
    n = max(1, max(len(s["neighbours"]) for s in batch))
    t = batch[0]["target"].shape[0]
    xy = np.zeros((len(batch), n, t, 2), np.float32)
    lane = np.zeros((len(batch), n), np.int64)
    mask = np.zeros((len(batch), n), bool)
    for i, s in enumerate(batch):
        k = len(s["neighbours"])
        xy[i, :k], lane[i, :k], mask[i, :k] = s["neighbours"], s["lanes"], True
    return {"target_xy": np.stack([s["target"] for s in batch]).astype(np.float32),
            "neighbour_xy": xy, "neighbour_lane": lane, "neighbour_mask": mask}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model", metavar="MODEL.onnx", help="graph of 'hltp-export onnx --inputs tracks'")
    parser.add_argument("trajectories", metavar="TRAJECTORIES.txt", help="NGSIM raw file (18 columns, feet)")
    parser.add_argument("--vehicles", type=int, default=3, metavar="N", help="vehicles to predict (default 3)")
    args = parser.parse_args(argv)

    session = ort.InferenceSession(args.model, providers=["CPUExecutionProvider"])
    meta = session.get_modelmeta().custom_metadata_map
    if meta.get("hltp.graph") != "tracks":
        print(f"{args.model}: not a tracks graph (export it with --inputs tracks)", file=sys.stderr)
        return 2
    hist_steps, rate = int(meta["history_steps"]), float(meta["sample_rate_hz"])
    frames_per_step = int(round(FRAME_HZ / rate))
    lat_names, lon_names = json.loads(meta["lat_classes"]), json.loads(meta["lon_classes"])
    batch = scenes(read_ngsim(args.trajectories), hist_steps, frames_per_step, args.vehicles)
    if not batch:
        print(f"{args.trajectories}: no vehicle has {hist_steps} steps of history", file=sys.stderr)
        return 2
    names = [o.name for o in session.get_outputs()]
    got = dict(zip(names, session.run(None, graph_inputs(batch))))
    traj = got["traj"]                                  # (B, M, T_f, 5) mu_x, mu_y, sigma_x, sigma_y, rho
    if "lat_prob" in got:
        mode_prob = (got["lon_prob"][:, :, None] * got["lat_prob"][:, None, :]).reshape(len(batch), -1)
    else:
        mode_prob = np.ones((len(batch), 1), np.float32)
    horizon = [k for k in range(traj.shape[2]) if round((k + 1) / rate, 6) % 1 == 0]  # whole seconds
    for i, scene in enumerate(batch):
        best = int(mode_prob[i].argmax())
        lon, lat = divmod(best, len(lat_names))        # mode m = lon * n_lat + lat
        label = f"{lat_names[lat]} / {lon_names[lon]}" if "lat_prob" in got else "single mode"
        x0, y0 = scene["target"][-1]
        print(f"vehicle {scene['vehicle']} at frame {scene['frame']} ({len(scene['neighbours'])} others "
              f"seen): {label} (p = {mode_prob[i, best]:.2f})")
        for k in horizon:
            mx, my, sx, sy, _ = traj[i, best, k]
            print(f"  +{(k + 1) / rate:.0f} s: dx {mx:7.2f} m  dy {my:7.2f} m  (x {x0 + mx:8.2f} m, "
                  f"y {y0 + my:8.2f} m)  sigma {sx:.2f} / {sy:.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())

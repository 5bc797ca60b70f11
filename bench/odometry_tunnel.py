#!/usr/bin/env python3
"""lidarcal odometry against KISS-ICP (with its own deskewing) on the simulated tunnel, in the
same run, on the same scan folders: per-frame time, whole-process time, and drift against the
simulator's truth, for each of the two VLP-16s of the demo's rig, on several seeds.

  bench/run_odometry_tunnel.sh [--seeds A-B] [--duration S] [--profile P]

Each seed: `lidarcal simulate` writes the demo's lidar_a and lidar_b (VLP-16, 10 Hz, per-point
times, lidar_b's clock 37 ms late) on the chosen profile in the tunnel; then, one after the
other on the same files, `lidarcal odometry --scans DIR` with no config (whole process timed)
and KISS-ICP 1.2.3 with its defaults and deskewing on (a separate Python process, timed whole,
which also reports its registration time alone: `register_frame` per scan, reading excluded).

Drift: for every start frame and segment length L in 10, 20, 30 m of travelled path (the
tunnel's scale; KITTI's metric uses 100-800 m), the translation error of the estimated
relative pose against the truth's over L, in percent of L, averaged; and the end-point error
over the whole run in percent of its length. Each pose is stamped at its sweep's middle on its lidar's clock,
and the simulator's dense truth (ten samples a scan) interpolated at that instant on the
simulation's clock (the stamp less the lidar's clock offset from truth.json).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

BIN = os.environ.get("LIDARCAL_BIN", "target/release/lidarcal")

SIM = """seed = {seed}
duration_s = {duration}
profile = "{profile}"
world = "tunnel"
speed_mps = 1.0

[[body]]
min_m = [-0.45, -0.22, -0.15]
max_m = [0.45, 0.22, 0.15]

[[lidar]]
name = "lidar_a"
model = "vlp16"
rate_hz = 10.0
translation_m = [0.2, 0.0, 0.75]
rotation_xyzw = [0.0, 0.0, 0.0, 1.0]
range_noise_m = 0.01
dropout = 0.0
max_range_m = 100.0
clock_offset_s = 0.0
motion_distortion = true

[[lidar]]
name = "lidar_b"
model = "vlp16"
rate_hz = 10.0
translation_m = [-0.3, 0.32, 0.75]
rotation_xyzw = [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]
range_noise_m = 0.01
dropout = 0.0
max_range_m = 100.0
clock_offset_s = 0.037
motion_distortion = true
"""

PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "<u1", ("U", 2): "<u2", ("U", 4): "<u4",
             ("I", 1): "<i1", ("I", 2): "<i2", ("I", 4): "<i4"}


def read_pcd(path):
    """Points (n x 3) and per-point times of a binary PCD with fields x y z ... t."""
    data = open(path, "rb").read()
    header, fields, sizes, types, count = {}, [], [], [], 0
    pos = 0
    while True:
        end = data.index(b"\n", pos)
        line = data[pos:end].decode().strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *rest = line.split()
        header[key] = rest
        if key == "DATA":
            break
    fields, sizes, types = header["FIELDS"], [int(s) for s in header["SIZE"]], header["TYPE"]
    count = int(header["POINTS"][0])
    if header["DATA"][0] != "binary":
        raise SystemExit(f"{path}: only binary PCD is read here")
    dtype = np.dtype([(f, PCD_TYPES[(t, s)]) for f, s, t in zip(fields, sizes, types)])
    rows = np.frombuffer(data, dtype=dtype, count=count, offset=pos)
    xyz = np.stack([rows["x"], rows["y"], rows["z"]], axis=1).astype(np.float64)
    ok = np.isfinite(xyz).all(axis=1)
    return xyz[ok], rows["t"][ok].astype(np.float64)


def kiss_process(folder, out):
    """Run KISS-ICP over a scan folder (this process is timed whole by the caller)."""
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    stamps = [float(x) for x in open(os.path.join(folder, "timestamps.txt"))]
    files = sorted(f for f in os.listdir(folder) if f.endswith(".pcd"))
    cfg = load_config(None, None)  # its defaults: 100 m range, 1 m voxels
    cfg.data.deskew = True
    cfg.registration.max_num_threads = 2
    odo = KissICP(cfg)
    rows, times = [], []
    for f, stamp in zip(files, stamps):
        xyz, t = read_pcd(os.path.join(folder, f))
        lo, hi = t.min(), t.max()
        normalised = (t - lo) / (hi - lo) if hi > lo else np.zeros_like(t)
        t0 = time.perf_counter()
        odo.register_frame(xyz, normalised)
        times.append(time.perf_counter() - t0)
        p = odo.last_pose
        q = Rotation.from_matrix(p[:3, :3]).as_quat()
        # KISS-ICP deskews to the sweep's middle: the pose is the middle's.
        rows.append((stamp + 0.5 * (lo + hi), *p[:3, 3], *q))
    np.savetxt(out, np.array(rows), fmt="%.9f")
    json.dump({"registration_s": sum(times), "median_ms": 1e3 * float(np.median(times)),
               "frames": len(times)}, open(out + ".json", "w"))


def load_tum(path):
    d = np.loadtxt(path, comments="#", ndmin=2)
    return d[:, 0], d[:, 1:4], Rotation.from_quat(d[:, 4:8])


def truth_of(sim, lidar):
    """The lidar's true trajectory file (the dense one when the simulator wrote it) and its
    clock offset: a pose stamped t on the lidar's clock is the truth's at t - offset."""
    dense = os.path.join(sim, f"truth_{lidar}_dense.tum")
    path = dense if os.path.exists(dense) else os.path.join(sim, f"truth_{lidar}.tum")
    lidars = json.load(open(os.path.join(sim, "truth.json")))["lidars"]
    offset = next(entry["clock_offset_s"] for entry in lidars if entry["name"] == lidar)
    return path, offset


def drift(truth_path, est_path, clock_offset_s=0.0):
    """Mean segment drift over 10/20/30 m [%] and end drift [% of the path]."""
    tt, pt, rt = load_tum(truth_path)
    te, pe, re = load_tum(est_path)
    te = te - clock_offset_s
    ok = (te >= tt[0]) & (te <= tt[-1])
    te, pe, re = te[ok], pe[ok], re[ok]
    rt2 = Slerp(tt, rt)(te)
    pt2 = np.stack([np.interp(te, tt, pt[:, k]) for k in range(3)], axis=1)
    step = np.linalg.norm(np.diff(pt2, axis=0), axis=1)
    dist = np.concatenate([[0.0], np.cumsum(step)])
    errs = []
    for length in (10.0, 20.0, 30.0):
        for i in range(0, len(te)):
            j = np.searchsorted(dist, dist[i] + length)
            if j >= len(te):
                break
            true_rel = rt2[i].inv().apply(pt2[j] - pt2[i])
            true_rot = rt2[i].inv() * rt2[j]
            est_rel = re[i].inv().apply(pe[j] - pe[i])
            errs.append(np.linalg.norm(true_rot.inv().apply(est_rel - true_rel)) / length)
    end_true = rt2[0].inv().apply(pt2[-1] - pt2[0])
    end_est = re[0].inv().apply(pe[-1] - pe[0])
    end = np.linalg.norm(end_est - end_true) / max(dist[-1], 1e-9)
    seg = 100.0 * float(np.mean(errs)) if errs else float("nan")
    return seg, 100.0 * end, dist[-1]


def timed(cmd, **kw):
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {done.stderr[-2000:]}")
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="1-3")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--profile", default="legged")
    ap.add_argument("--kiss", help=argparse.SUPPRESS)  # internal: run KISS-ICP on this folder
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.kiss:
        return kiss_process(args.kiss, args.out)
    a, b = (int(x) for x in args.seeds.split("-"))
    print(f"# {args.profile}, {args.duration} s, tunnel, two VLP-16 at 10 Hz; seeds {a}-{b}; "
          f"lidarcal {BIN} (no config), KISS-ICP 1.2.3 (defaults, deskew on, 2 threads)")
    print("seed lidar    frames | lidarcal s  ms/frame  seg %  end % | KISS reg s  ms/frame "
          "whole s  seg %  end % | lidarcal/KISS-reg  lidarcal/KISS-whole")
    ratios, wins, rows = [], 0, 0
    for seed in range(a, b + 1):
        with tempfile.TemporaryDirectory() as tmp:
            cfg = os.path.join(tmp, "sim.toml")
            open(cfg, "w").write(SIM.format(seed=seed, duration=args.duration, profile=args.profile))
            sim = os.path.join(tmp, "sim")
            timed([BIN, "simulate", "--config", cfg, "--out", sim])
            for lidar in ("lidar_a", "lidar_b"):
                folder = os.path.join(sim, lidar)
                truth, offset = truth_of(sim, lidar)
                ours = os.path.join(tmp, f"{lidar}.tum")
                t_ours = timed([BIN, "odometry", "--scans", folder, "--out", ours, "--quiet"])
                kiss = os.path.join(tmp, f"{lidar}_kiss.tum")
                t_kiss = timed([sys.executable, os.path.abspath(__file__), "--kiss", folder,
                                "--out", kiss], env={**os.environ, "OMP_NUM_THREADS": "2"})
                k = json.load(open(kiss + ".json"))
                seg_o, end_o, _ = drift(truth, ours, offset)
                seg_k, end_k, _ = drift(truth, kiss, offset)
                n = k["frames"]
                ratio = t_ours / k["registration_s"]
                ratios.append(ratio)
                rows += 1
                wins += seg_o < seg_k
                print(f"{seed:4d} {lidar}  {n:5d} | {t_ours:9.2f}  {1e3 * t_ours / n:8.2f}  "
                      f"{seg_o:5.2f}  {end_o:5.2f} | {k['registration_s']:10.2f}  "
                      f"{k['median_ms']:8.2f} {t_kiss:8.2f}  {seg_k:5.2f}  {end_k:5.2f} | "
                      f"{ratio:17.2f}  {t_ours / t_kiss:19.2f}", flush=True)
    print(f"median lidarcal whole process / KISS-ICP registration: {np.median(ratios):.2f}x; "
          f"lidarcal drifts less on {wins} of {rows}")


if __name__ == "__main__":
    main()

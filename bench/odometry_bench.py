#!/usr/bin/env python3
"""lidarcal odometry against KISS-ICP, small_gicp and Open3D on the same scan folders, 2 threads.

Run:  bench/run_odometry_bench.sh [--config ODOMETRY.toml]
(--config: `lidarcal odometry --config` for lidarcal's runs; default: no config.)
Per-frame time: lidarcal = whole process (start, file loading, odometry, writing) / frames,
median of 5 runs; peers = median of their per-frame registration call (files preloaded).
Agreement: per frame, the difference of lidarcal's relative motion from KISS-ICP's and from
small_gicp's, and the nearer of the two (the acceptance metric).
"""
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.spatial.transform import Rotation

import odometry_peers as peers

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(ROOT, "..", "shared", "data")
BIN = os.environ.get("LIDARCAL_BIN", os.path.join(ROOT, "target", "release", "lidarcal"))
CONFIG = []


def read_tum(path):
    rows = np.loadtxt(path, comments="#")
    out = []
    for r in rows:
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(r[4:8]).as_matrix()
        T[:3, 3] = r[1:4]
        out.append(T)
    return out


def diff(a, b):
    e = np.linalg.inv(np.array(a)) @ np.array(b)
    return np.linalg.norm(e[:3, 3]) * 100, np.rad2deg(np.linalg.norm(Rotation.from_matrix(e[:3, :3]).as_rotvec()))


def as_bin_folder(files, loader, tmp):
    """Peers read KITTI .bin; convert other formats once (outside any timing)."""
    os.makedirs(tmp, exist_ok=True)
    scans = [loader(f) for f in files]
    return scans


def load_pcd_xyz(path):
    import open3d as o3d

    return np.asarray(o3d.io.read_point_cloud(path).points, dtype=np.float64)


def run_case(name, folder, pattern, rate, loader):
    files = sorted(glob.glob(os.path.join(folder, pattern)))
    scans = [loader(f) for f in files]
    scans = [s[np.all(np.isfinite(s), axis=1)] for s in scans]
    kiss_poses, kiss_t = peers.kiss(scans, 100.0)
    sg_poses, sg_t = peers.small_gicp_odometry(scans)
    o3_poses, o3_t = peers.open3d_odometry(scans)
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "t.tum")
        runs = []
        for _ in range(5):
            t0 = time.perf_counter()
            subprocess.run([BIN, "odometry", "--scans", folder, "--rate", str(rate), "--out", out, "--quiet"] + CONFIG, check=True, capture_output=True)
            runs.append((time.perf_counter() - t0) / len(files))
        ours = read_tum(out)
    m = peers.motions
    ours_m, kiss_m, sg_m, o3_m = m(ours), m(kiss_poses), m(sg_poses), m(o3_poses)
    print(f"\n## {name}: {len(files)} scans")
    print(f"{'':12s} {'per-frame ms':>12s} {'vs KISS-ICP':>12s}")
    t_kiss = np.median(kiss_t) * 1e3
    for label, t in [("lidarcal", np.median(runs) * 1e3), ("KISS-ICP", t_kiss), ("small_gicp", np.median(sg_t) * 1e3), ("Open3D", np.median(o3_t) * 1e3)]:
        print(f"{label:12s} {t:12.1f} {t / t_kiss:11.2f}x")
    print(f"{'frame':>5s} {'vs KISS cm/deg':>16s} {'vs small_gicp':>16s} {'nearer':>14s} {'KISS vs sgicp':>16s} {'vs Open3D':>16s}")
    worst = (0.0, 0.0)
    for k in range(len(ours_m)):
        dk, ds, do, dks = diff(ours_m[k], kiss_m[k]), diff(ours_m[k], sg_m[k]), diff(ours_m[k], o3_m[k]), diff(kiss_m[k], sg_m[k])
        near = min(dk, ds, key=lambda d: max(d[0] / 2.0, d[1] / 0.1))
        worst = (max(worst[0], near[0]), max(worst[1], near[1]))
        print(f"{k + 1:5d} {dk[0]:8.2f}/{dk[1]:6.3f} {ds[0]:8.2f}/{ds[1]:6.3f} {near[0]:6.2f}/{near[1]:6.3f} {dks[0]:8.2f}/{dks[1]:6.3f} {do[0]:8.2f}/{do[1]:6.3f}")
    print(f"worst frame vs the nearer peer: {worst[0]:.2f} cm, {worst[1]:.3f} deg")
    sys.stdout.flush()


def main():
    if not os.path.isdir(DATA):
        print(f"SKIPPED: {DATA} not found")
        return
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    if "--config" in sys.argv:
        CONFIG.extend(["--config", os.path.abspath(sys.argv[sys.argv.index("--config") + 1])])
        print(f"lidarcal odometry {' '.join(CONFIG)}")
    run_case("mulls_kitti_like (HDL-64E)", os.path.join(DATA, "mulls_kitti_like", "bin_xyzi"), "*.bin", 10, peers.load_bin)
    run_case("balm_realworld (hand-held, 3-30 deg/frame)", os.path.join(DATA, "balm_realworld", "bin_xyzi"), "*.bin", 2, peers.load_bin)
    run_case("ouster_sdk_tests OS-0 8-beam", os.path.join(DATA, "ouster_sdk_tests", "pcd", "osf_fw32_10scans"), "*.pcd", 10, load_pcd_xyz)


if __name__ == "__main__":
    main()

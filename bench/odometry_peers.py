#!/usr/bin/env python3
"""Per-frame odometry of KISS-ICP, small_gicp (GICP scan-to-scan) and Open3D (GICP scan-to-scan)
on a folder of KITTI .bin scans, 2 threads; writes their relative motions as JSON and prints the
per-frame time medians. Used by run_odometry_bench.sh, which also runs lidarcal on the same files.
"""
import argparse
import glob
import json
import os
import time

import numpy as np


def load_bin(path):
    return np.fromfile(path, dtype=np.float32).reshape(-1, 4)[:, :3].astype(np.float64)


def kiss(scans, max_range):
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    cfg = KISSConfig()
    cfg.data.max_range = max_range
    cfg.data.deskew = False
    cfg.mapping.voxel_size = max_range / 100.0
    cfg.registration.max_num_threads = 2
    odo = KissICP(cfg)
    poses, times = [], []
    for s in scans:
        t0 = time.perf_counter()
        odo.register_frame(s, np.zeros(len(s)))
        times.append(time.perf_counter() - t0)
        poses.append(odo.last_pose.copy())
    return poses, times


def small_gicp_odometry(scans):
    import small_gicp

    poses, times = [np.eye(4)], [0.0]
    for a, b in zip(scans[:-1], scans[1:]):
        t0 = time.perf_counter()
        r = small_gicp.align(a, b, registration_type="GICP", downsampling_resolution=0.25, max_correspondence_distance=1.0, num_threads=2)
        times.append(time.perf_counter() - t0)
        poses.append(poses[-1] @ r.T_target_source)
    return poses, times[1:]


def open3d_odometry(scans):
    import open3d as o3d

    reg = o3d.pipelines.registration
    poses, times = [np.eye(4)], []
    prev = None
    for s in scans:
        t0 = time.perf_counter()
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(s)).voxel_down_sample(0.25)
        pc.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(10))
        if prev is not None:
            init = np.linalg.inv(poses[-2]) @ poses[-1] if len(poses) > 1 else np.eye(4)
            r = reg.registration_generalized_icp(pc, prev, 1.0, init, reg.TransformationEstimationForGeneralizedICP(), reg.ICPConvergenceCriteria(max_iteration=50))
            poses.append(poses[-1] @ r.transformation)
            times.append(time.perf_counter() - t0)
        prev = pc
    return poses, times


def motions(poses):
    return [(np.linalg.inv(a) @ b).tolist() for a, b in zip(poses[:-1], poses[1:])]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scans", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--max-range", type=float, default=100.0)
    ap.add_argument("--peers", default="kiss,small_gicp,open3d")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    files = sorted(glob.glob(os.path.join(args.scans, "*.bin")))
    scans = [load_bin(f) for f in files]
    out = {}
    for name, fn in [("kiss", lambda: kiss(scans, args.max_range)), ("small_gicp", lambda: small_gicp_odometry(scans)), ("open3d", lambda: open3d_odometry(scans))]:
        if name not in args.peers.split(","):
            continue
        poses, times = fn()
        out[name] = {"motions": motions(poses), "median_frame_ms": float(np.median(times) * 1e3), "frames": len(scans)}
        print(f"{name:12s} median per frame {np.median(times) * 1e3:8.1f} ms over {len(times)} frames")
    with open(args.out, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()

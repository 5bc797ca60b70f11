#!/usr/bin/env python3
"""The small_gicp pair's own large planes as a judge of its motion (the two-frame check against koide3's reference).

The pair's reference (`T_target_source.txt`) is koide3's GICP result, not ground truth. This
script asks the scans themselves: it fits the large planes of the target (floor, ceiling,
walls: RANSAC, then least squares on the points within 2 cm), takes the source points that the
reference puts within 5 cm of each and inside its footprint, fits them too, and reports, for
each candidate motion, the angle between the source plane's normal carried into the target and
the target's normal, and the offset between the planes at the source patch's centroid. A plane
fitted to thousands of points spread over metres is free of the ring sampling that biases a
registration of one sweep against another; what is left is how planar the surfaces are.

Candidates, all on the same two files in the same run: the reference; `lidarcal odometry`
(two-scan folder, `target.ply` first, no config); KISS-ICP (its defaults for 100 m: 1 m voxels,
no deskewing); small_gicp's GICP at 0.25 m as in `odometry_peers.py`.

    LIDARCAL_BIN=target/release/lidarcal bench/.venv/bin/python bench/pair_planes.py
"""
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DATA = os.path.join(ROOT, "..", "shared", "data", "small_gicp")
BIN = os.environ.get("LIDARCAL_BIN", os.path.join(ROOT, "target", "release", "lidarcal"))


def load(name):
    import open3d as o3d

    a = np.asarray(o3d.io.read_point_cloud(os.path.join(DATA, name)).points)
    a = a[np.isfinite(a).all(1)]
    return a[np.linalg.norm(a, axis=1) > 0.5]


def fit(pts):
    c = pts.mean(0)
    _, s, vt = np.linalg.svd(pts - c, full_matrices=False)
    n = vt[2]
    return (n if n @ c < 0 else -n), c, s


def target_planes(a, count=10, min_points=2500):
    """Large planes of `a`: (normal, centroid, inlier points), normals towards the sensor."""
    import open3d as o3d

    o3d.utility.random.seed(0)
    rest = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(a))
    out = []
    for _ in range(count):
        _, idx = rest.segment_plane(0.03, 3, 2000)
        pts = np.asarray(rest.points)[idx]
        if len(pts) < min_points:
            break
        n, c, _ = fit(pts)
        pts = pts[np.abs((pts - c) @ n) < 0.02]
        n, c, _ = fit(pts)
        out.append((n, c, pts))
        rest = rest.select_by_index(idx, invert=True)
    return out


def apply(t, pts):
    return pts @ t[:3, :3].T + t[:3, 3]


def source_patch(src, t_ref, plane, min_points=1500):
    """The source points the reference puts on the target plane's patch (within 5 cm of it and
    within 0.3 m of one of its points, in the plane)."""
    from scipy.spatial import cKDTree

    n, c, pts = plane
    q = apply(t_ref, src)
    near = np.abs((q - c) @ n) < 0.05
    # In-plane footprint: distance to the nearest target inlier, projected.
    basis = np.linalg.svd(np.eye(3) - np.outer(n, n))[0][:, :2]
    tree = cKDTree((pts - c) @ basis)
    d, _ = tree.query((q[near] - c) @ basis)
    sel = np.flatnonzero(near)[d < 0.3]
    if len(sel) < min_points:
        return None
    return src[sel]


def tum_motion(path):
    from scipy.spatial.transform import Rotation

    row = np.loadtxt(path)[-1]
    t = np.eye(4)
    t[:3, :3] = Rotation.from_quat(row[4:8]).as_matrix()
    t[:3, 3] = row[1:4]
    return t


def candidates(tgt, src):
    out = {"reference": np.loadtxt(os.path.join(DATA, "T_target_source.txt"))}
    with tempfile.TemporaryDirectory() as tmp:
        scans = os.path.join(tmp, "scans")
        os.makedirs(scans)
        os.symlink(os.path.join(DATA, "target.ply"), os.path.join(scans, "000_target.ply"))
        os.symlink(os.path.join(DATA, "source.ply"), os.path.join(scans, "001_source.ply"))
        tum = os.path.join(tmp, "out.tum")
        subprocess.run([BIN, "odometry", "--scans", scans, "--rate", "10", "--out", tum, "--quiet"],
                       check=True, capture_output=True)
        out["lidarcal"] = tum_motion(tum)
    sys.path.insert(0, HERE)
    import odometry_peers as peers

    poses, _ = peers.kiss([tgt, src], 100.0)
    out["KISS-ICP"] = np.linalg.inv(poses[0]) @ poses[1]
    out["small_gicp 0.25"] = peers.small_gicp_odometry([tgt, src])[0][1]
    return out


def rotation_deg(t):
    return np.degrees(np.arccos(np.clip((np.trace(t[:3, :3]) - 1) / 2, -1, 1)))


def main():
    if not os.path.isdir(DATA):
        print(f"SKIPPED: {DATA} not found")
        return
    tgt, src = load("target.ply"), load("source.ply")
    cands = candidates(tgt, src)
    t_ref = cands["reference"]
    planes = []
    for plane in target_planes(tgt):
        patch = source_patch(src, t_ref, plane)
        if patch is not None:
            planes.append((plane, patch))
    kind = lambda n: "floor" if n[2] > 0.9 else "ceiling" if n[2] < -0.9 else "wall"
    print(f"{len(planes)} planes seen by both scans (target / source points):")
    for (n, c, pts), patch in planes:
        print(f"  {kind(n):7s} normal {np.round(n, 3)} at {np.linalg.norm(c):4.1f} m: {len(pts)} / {len(patch)}")
    print()
    header = " ".join(f"{kind(p[0][0]):>8s}" for p in planes)
    print(f"{'candidate':16s} {'from ref cm / deg':>18s} | normal angle deg: {header} | offset cm: {header}")
    for name, t in cands.items():
        d = np.linalg.inv(t_ref) @ t
        angles, offsets = [], []
        for (n, c, _), patch in planes:
            ns, cs, _ = fit(patch)
            n2 = t[:3, :3] @ ns
            c2 = t[:3, :3] @ cs + t[:3, 3]
            angles.append(np.degrees(np.arccos(np.clip(abs(n2 @ n), -1, 1))))
            offsets.append(100 * (c2 - c) @ n)
        diff = f"{100 * np.linalg.norm(d[:3, 3]):6.2f} / {rotation_deg(d):5.3f}"
        print(f"{name:16s} {diff:>18s} | {'':17s} " + " ".join(f"{a:8.3f}" for a in angles)
              + f" | {'':10s} " + " ".join(f"{o:8.2f}" for o in offsets))
        rms_a = np.sqrt(np.mean(np.square(angles)))
        rms_o = np.sqrt(np.mean(np.square(offsets)))
        print(f"{'':16s} {'':18s}   rms {rms_a:.3f} deg, {rms_o:.2f} cm over {len(planes)} planes")


if __name__ == "__main__":
    main()

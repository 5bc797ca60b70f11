#!/usr/bin/env python3
"""Per-step honesty of `lidarcal odometry`'s motion covariances, and its drift, on many seeds of
the simulated tunnel (the covariance and drift figures of BENCHMARK.md).

  bench/.venv/bin/python bench/odometry_nees.py [--seeds 1-20] [--duration 30] [--profile legged]
      [--config FILE] [--drift HALF_WIDTH,HEIGHT]

Each seed: `lidarcal simulate` writes the two VLP-16s of `odometry_tunnel.py`'s rig; `lidarcal
odometry --scans DIR --cov-out FILE` with no config runs on each. For every step (consecutive
poses) the error of the estimated relative motion against the truth's, interpolated at the same
instants (the simulator's dense truth, on the simulation's clock), as a right perturbation `true_step^-1 * est_step` = Exp(xi), xi = [rho; phi] (the
covariance file's convention), and its NEES xi^T C^-1 xi with the step's stated covariance C.
Printed per lidar and seed: the mean and median NEES (chi-square(6): mean 6, median 5.35), the
share of steps above the chi-square(6) 99.9% quantile (22.46), the mean of each axis' squared
z-score, and the segment drift over 10-30 m (as in odometry_tunnel.py). The last lines pool
every step of every seed per lidar.
"""
import argparse
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from odometry_tunnel import BIN, SIM, drift, load_tum, truth_of  # noqa: E402

CHI2_6_999 = 22.4577


def read_cov(path):
    d = np.loadtxt(path, comments="#", ndmin=2)
    return d[:, 0], d[:, 1:].reshape(-1, 6, 6)


def so3_log_right_jacobian_inv_rho(rot, trans):
    """xi = [rho; phi] of an SE(3) element (R, t) with t = V(phi) rho (Sophus' Exp)."""
    phi = rot.as_rotvec()
    a = np.linalg.norm(phi)
    if a < 1e-9:
        return np.concatenate([trans, phi])
    k = phi / a
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    v = np.eye(3) + (1 - np.cos(a)) / a * kx + (a - np.sin(a)) / a * kx @ kx
    return np.concatenate([np.linalg.solve(v, trans), phi])


def step_errors(truth_path, est_path, cov_path, clock_offset_s):
    tt, pt, rt = load_tum(truth_path)
    te, pe, re = load_tum(est_path)
    tc, cov = read_cov(cov_path)
    te, tc = te - clock_offset_s, tc - clock_offset_s
    slerp = Slerp(tt, rt)
    out = []
    for i in range(1, len(te)):
        if te[i - 1] < tt[0] or te[i] > tt[-1]:
            continue
        j = np.searchsorted(tc, te[i] - 1e-6)
        if j >= len(tc) or abs(tc[j] - te[i]) > 1e-6:
            continue
        p0 = np.array([np.interp(te[i - 1], tt, pt[:, k]) for k in range(3)])
        p1 = np.array([np.interp(te[i], tt, pt[:, k]) for k in range(3)])
        r0, r1 = slerp([te[i - 1], te[i]])
        true_r = r0.inv() * r1
        true_t = r0.inv().apply(p1 - p0)
        est_r = re[i - 1].inv() * re[i]
        est_t = re[i - 1].inv().apply(pe[i] - pe[i - 1])
        # true^-1 * est
        d_r = true_r.inv() * est_r
        d_t = true_r.inv().apply(est_t - true_t)
        xi = so3_log_right_jacobian_inv_rho(d_r, d_t)
        c = cov[j]
        try:
            nees = float(xi @ np.linalg.solve(c, xi))
        except np.linalg.LinAlgError:
            continue
        z2 = xi ** 2 / np.diag(c)
        # The share of the NEES along the covariance's best-known direction (its smallest
        # eigenvalue): where a covariance too thin in one direction shows.
        w, v = np.linalg.eigh(c)
        best = float((v[:, 0] @ xi) ** 2 / w[0]) / max(nees, 1e-300)
        out.append((te[i], nees, z2, best))
    return out


def summary(rows):
    n = np.array([r[1] for r in rows])
    z2 = np.array([r[2] for r in rows])
    axes = " ".join(f"{v:5.2f}" for v in z2.mean(axis=0))
    return (f"{len(n):6d} {n.mean():7.2f} {np.median(n):6.2f} {100 * np.mean(n > CHI2_6_999):6.2f}%"
            f" | {axes}")


def best_direction_share(rows):
    """The share of the summed NEES that lies along each step's best-known direction (the
    stated covariance's smallest eigenvalue), over the steps beyond the 99.9% quantile and over
    all steps (1/6 each if the covariance's shape were right in every direction)."""
    n = np.array([r[1] for r in rows])
    along = np.array([r[3] for r in rows]) * n
    tail = n > CHI2_6_999
    return along[tail].sum() / max(n[tail].sum(), 1e-300), along.sum() / n.sum()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="1-20")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--profile", default="legged")
    ap.add_argument("--keep", help="write each seed's step errors under this folder")
    ap.add_argument("--config", help="an odometry config for `lidarcal odometry` (default: none)")
    ap.add_argument("--drift", metavar="HALF_WIDTH,HEIGHT",
                    help="the tunnel's mean half-width and height [m], without the duct that "
                         "would come down to the lidars in a low drift (default: the "
                         "simulator's 3,4 with its duct; a narrow drift: 1.6,3)")
    args = ap.parse_args()
    section = ""
    if args.drift:
        hw, h = (float(x) for x in args.drift.split(","))
        section = f"tunnel_half_width_m = {hw}\ntunnel_height_m = {h}\ntunnel_duct_radius_m = 0.0\n"
    sim_template = SIM.replace('world = "tunnel"\n', 'world = "tunnel"\n' + section)
    a, b = (int(x) for x in args.seeds.split("-"))
    print(f"# {args.profile}, {args.duration} s, tunnel {args.drift or '3,4'} (half-width, height), two VLP-16 at 10 Hz; seeds {a}-{b}; "
          f"lidarcal {BIN} odometry, config {args.config or 'none'}")
    print("seed lidar    steps  meanN   medN  >q999 | z^2 mean x y z rx ry rz | seg drift %")
    pooled = {"lidar_a": [], "lidar_b": []}
    drifts = {"lidar_a": [], "lidar_b": []}
    for seed in range(a, b + 1):
        with tempfile.TemporaryDirectory() as tmp:
            cfg = os.path.join(tmp, "sim.toml")
            open(cfg, "w").write(sim_template.format(seed=seed, duration=args.duration, profile=args.profile))
            sim = os.path.join(tmp, "sim")
            subprocess.run([BIN, "simulate", "--config", cfg, "--out", sim], check=True,
                           capture_output=True)
            for lidar in ("lidar_a", "lidar_b"):
                truth, offset = truth_of(sim, lidar)
                ours = os.path.join(tmp, f"{lidar}.tum")
                cov = os.path.join(tmp, f"{lidar}.cov")
                extra = ["--config", args.config] if args.config else []
                subprocess.run([BIN, "odometry", "--scans", os.path.join(sim, lidar), "--out", ours,
                                "--cov-out", cov, "--quiet", *extra], check=True,
                               capture_output=True)
                rows = step_errors(truth, ours, cov, offset)
                seg, _, _ = drift(truth, ours, offset)
                pooled[lidar] += rows
                drifts[lidar].append(seg)
                if args.keep:
                    os.makedirs(args.keep, exist_ok=True)
                    np.savetxt(os.path.join(args.keep, f"{seed}_{lidar}.txt"),
                               np.array([[r[0], r[1], *r[2], r[3]] for r in rows]), fmt="%.6g")
                    for src, ext in ((ours, "tum"), (cov, "cov"), (truth, "truth.tum")):
                        shutil.copy(src, os.path.join(args.keep, f"{seed}_{lidar}.{ext}"))
                print(f"{seed:4d} {lidar} {summary(rows)} | {seg:5.2f}", flush=True)
    for lidar, rows in pooled.items():
        d = np.array(drifts[lidar])
        print(f"all  {lidar} {summary(rows)} | max {d.max():5.2f} median {np.median(d):5.2f}")
    for lidar, rows in pooled.items():
        tail, every = best_direction_share(rows)
        print(f"{lidar}: share of the NEES along the stated covariance's best-known direction: "
              f"{tail:.2f} over the steps beyond the 99.9% quantile, {every:.2f} over all")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""lidarcal handeye against every OpenCV hand-eye method, on the same files, with the
Cramer-Rao bound of the consecutive-pair model (see ../../shared/CONTEXT.md).

Run:  bench/run_handeye_vs_opencv.sh [--trials 50]
It builds second-sensor cases from the real trajectories in ../shared/data/evo_testdata
(EuRoC V1_02, TUM fr2_desk, KITTI 00) and from synthetic motion: 200 poses at 5 Hz re-based at
the first pose, X = lidar_a_from_lidar_b fixed, per-step noise 0.1 deg / 5 mm on both sensors,
trajectories = chains of the measured motions. lidarcal reads the TUM files (and, in the "cov"
rows, the covariance files); OpenCV gets the absolute poses (A as gripper-to-base, the inverse of
B as target-to-camera). RMSE over trials, ratio to the bound, median wall time per solve
(lidarcal: the whole process, file reading included; OpenCV: the function call).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(ROOT, "..", "shared", "data", "evo_testdata")
BIN = os.path.join(ROOT, "target", "release", "lidarcal")
ROT_STD = np.deg2rad(0.1)
TRANS_STD = 0.005
X_T = np.array([0.3, -0.2, 0.15])
X_R = Rotation.from_rotvec([0.3, -0.4, 1.2]).as_matrix()
OPENCV = {
    "opencv-tsai": cv2.CALIB_HAND_EYE_TSAI,
    "opencv-park": cv2.CALIB_HAND_EYE_PARK,
    "opencv-horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "opencv-andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "opencv-daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


def hat(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def pose(R, t):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def read_tum(path):
    rows = np.loadtxt(path, comments="#")
    return rows[:, 0], [pose(Rotation.from_quat(r[4:8]).as_matrix(), r[1:4]) for r in rows]


def read_euroc(path):
    rows = np.loadtxt(path, delimiter=",", comments="#")
    return rows[:, 0] * 1e-9, [pose(Rotation.from_quat([r[5], r[6], r[7], r[4]]).as_matrix(), r[1:4]) for r in rows]


def read_kitti(path, times):
    rows = np.loadtxt(path)
    t = np.loadtxt(times)
    out = []
    for r in rows:
        m = r.reshape(3, 4)
        u, _, vt = np.linalg.svd(m[:, :3])
        out.append(pose(u @ vt, m[:, 3]))
    return t, out


def resample(t, poses, n=200, rate=5.0):
    # The pose nearest to each 5 Hz instant, stamped with that instant (ground truth has gaps:
    # the same pose may be picked twice, which is then a motion of zero, not a repeated stamp).
    target = t[0] + np.arange(n) / rate
    idx = [int(np.argmin(np.abs(t - s))) for s in target]
    base = np.linalg.inv(poses[idx[0]])
    return target, [base @ poses[i] for i in idx]


def synthetic(n=200, rate=5.0):
    # Same sum-of-sinusoids idea as lidarcal-sim, independently written.
    t = np.arange(n) / rate
    f = [(0.05, 3.0), (0.07, 2.5), (0.09, 0.6), (0.11, 0.5), (0.08, 0.45), (0.06, 1.2)]
    out = []
    for s in t:
        v = [a * np.sin(2 * np.pi * fr * s + k) for k, (fr, a) in enumerate(f)]
        out.append(pose(Rotation.from_rotvec(v[3:]).as_matrix(), v[:3]))
    base = np.linalg.inv(out[0])
    return t, [base @ p for p in out]


def make_trial(poses, rng):
    X = pose(X_R, X_T)
    Xi = np.linalg.inv(X)
    a_abs, b_abs = [np.eye(4)], [np.eye(4)]
    A_true, B_true = [], []
    for k in range(len(poses) - 1):
        A = np.linalg.inv(poses[k]) @ poses[k + 1]
        B = Xi @ A @ X
        A_true.append(A)
        B_true.append(B)
        for M, out in ((A, a_abs), (B, b_abs)):
            R = M[:3, :3] @ Rotation.from_rotvec(rng.normal(0, ROT_STD, 3)).as_matrix()
            tt = M[:3, 3] + rng.normal(0, TRANS_STD, 3)
            out.append(out[-1] @ pose(R, tt))
    return a_abs, b_abs, A_true, B_true


def fisher(A_true, B_true):
    """Fisher information of X (right perturbation, order x y z rx ry rz)."""
    S = np.diag([TRANS_STD**2] * 3 + [ROT_STD**2] * 3)
    info = np.zeros((6, 6))
    for A, B in zip(A_true, B_true):
        RA, tA, RB, tB = A[:3, :3], A[:3, 3], B[:3, :3], B[:3, 3]
        JX = np.zeros((6, 6))
        JX[:3, :3] = (RA - np.eye(3)) @ X_R
        JX[:3, 3:] = X_R @ hat(tB)
        JX[3:, 3:] = RA @ X_R @ (np.eye(3) - RB.T)
        Ja = np.zeros((6, 6))
        Ja[:3, :3] = RA
        Ja[:3, 3:] = -RA @ hat(X_T)
        Ja[3:, 3:] = RA
        Jb = np.zeros((6, 6))
        Jb[:3, :3] = -X_R @ RB
        Jb[3:, 3:] = -RA @ X_R
        C = Ja @ S @ Ja.T + Jb @ S @ Jb.T
        info += JX.T @ np.linalg.solve(C, JX)
    return info


def bound(info, basis):
    C = basis @ np.linalg.inv(basis.T @ info @ basis) @ basis.T
    return np.sqrt(np.trace(C[3:, 3:])), np.sqrt(np.trace(C[:3, :3]))


def error(R, t, basis):
    e_rot = Rotation.from_matrix(X_R.T @ R).as_rotvec()
    e_trans = X_R.T @ (t - X_T)  # right perturbation: t = t_X + R_X rho
    e = basis @ (basis.T @ np.concatenate([e_trans, e_rot]))
    return e[3:] @ e[3:], e[:3] @ e[:3]


def write_tum(path, times, poses):
    with open(path, "w") as f:
        for s, T in zip(times, poses):
            q = Rotation.from_matrix(T[:3, :3]).as_quat()
            f.write(f"{s:.9f} {T[0,3]:.9f} {T[1,3]:.9f} {T[2,3]:.9f} {q[0]:.12f} {q[1]:.12f} {q[2]:.12f} {q[3]:.12f}\n")


def write_cov(path, times):
    c = np.diag([TRANS_STD**2] * 3 + [ROT_STD**2] * 3).reshape(-1)
    with open(path, "w") as f:
        for s in times[1:]:
            f.write(f"{s:.9f} " + " ".join(f"{v:.9e}" for v in c) + "\n")


def run_lidarcal(tmp, times, a_abs, b_abs, with_cov):
    pa, pb = os.path.join(tmp, "a.tum"), os.path.join(tmp, "b.tum")
    write_tum(pa, times, a_abs)
    write_tum(pb, times, b_abs)
    cmd = [BIN, "handeye", "--a", pa, "--b", pb, "--json"]
    if with_cov:
        ca, cb = os.path.join(tmp, "a.cov"), os.path.join(tmp, "b.cov")
        write_cov(ca, times)
        write_cov(cb, times)
        cmd += ["--cov-a", ca, "--cov-b", cb]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    dt = time.perf_counter() - t0
    r = json.loads(out.stdout)
    R = Rotation.from_quat(r["rotation_xyzw"]).as_matrix()
    return R, np.array(r["translation_m"]), dt, r["observability"]["unobservable"]


def run_opencv(method, a_abs, b_abs):
    Rg = [T[:3, :3] for T in a_abs]
    tg = [T[:3, 3].reshape(3, 1) for T in a_abs]
    inv_b = [np.linalg.inv(T) for T in b_abs]
    Rt = [T[:3, :3] for T in inv_b]
    tt = [T[:3, 3].reshape(3, 1) for T in inv_b]
    t0 = time.perf_counter()
    R, t = cv2.calibrateHandEye(Rg, tg, Rt, tt, method=method)
    return R, t.reshape(3), time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=50)
    args = ap.parse_args()
    if not os.path.isdir(DATA):
        print(f"SKIPPED: {DATA} not found", file=sys.stderr)
    cases = [("synthetic 6-DoF", synthetic())]
    if os.path.isdir(DATA):
        cases = [
            ("EuRoC V1_02", resample(*read_euroc(os.path.join(DATA, "V102_groundtruth.csv")))),
            ("TUM fr2_desk", resample(*read_tum(os.path.join(DATA, "fr2_desk_groundtruth.txt")))),
            ("KITTI 00 (planar)", resample(*read_kitti(os.path.join(DATA, "KITTI_00_gt.txt"), os.path.join(DATA, "KITTI_00_gt_times.txt")))),
        ] + cases
    print(f"# {args.trials} trials per case; noise 0.1 deg / 5 mm per step; 200 poses at 5 Hz")
    print(f"{'case':20s} {'method':20s} {'rot [deg]':>10s} {'trans [mm]':>10s} {'rot/CRB':>8s} {'trans/CRB':>9s} {'time [ms]':>10s}  note")
    for name, (times, poses) in cases:
        rng = np.random.default_rng(12345)
        planar = name.startswith("KITTI")
        sums, dts, notes = {}, {}, {}
        bounds = np.zeros(2)
        for trial in range(args.trials):
            a_abs, b_abs, A_true, B_true = make_trial(poses, rng)
            info = fisher(A_true, B_true)
            basis = np.eye(6)
            if planar:
                w, v = np.linalg.eigh(info)
                basis = v[:, 1:]  # the weakest direction (vertical translation) is not bounded
            br, bt = bound(info, basis)
            bounds += [br**2, bt**2]
            with tempfile.TemporaryDirectory() as tmp:
                for with_cov in (True, False):
                    key = "lidarcal mle" + (" +cov" if with_cov else "")
                    R, t, dt, unobs = run_lidarcal(tmp, times, a_abs, b_abs, with_cov)
                    er, et = error(R, t, basis)
                    s = sums.setdefault(key, np.zeros(2))
                    s += [er, et]
                    dts.setdefault(key, []).append(dt)
                    if unobs:
                        notes[key] = "unobservable: " + unobs[0]["label"]
            for key, m in OPENCV.items():
                R, t, dt = run_opencv(m, a_abs, b_abs)
                er, et = error(R, t, basis)
                s = sums.setdefault(key, np.zeros(2))
                s += [er, et]
                dts.setdefault(key, []).append(dt)
        b = np.sqrt(bounds / args.trials)
        print(f"{name:20s} {'Cramer-Rao bound':20s} {np.rad2deg(b[0]):10.4f} {b[1]*1e3:10.2f} {1:8.2f} {1:9.2f} {'':>10s}  {'observable directions only' if planar else ''}")
        for key, s in sums.items():
            rm = np.sqrt(s / args.trials)
            print(f"{name:20s} {key:20s} {np.rad2deg(rm[0]):10.4f} {rm[1]*1e3:10.2f} {rm[0]/b[0]:8.2f} {rm[1]/b[1]:9.2f} {np.median(dts[key])*1e3:10.2f}  {notes.get(key, '')}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()

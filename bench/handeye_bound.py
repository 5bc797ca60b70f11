#!/usr/bin/env python3
"""`lidarcal handeye` with its default flags against the Cramer-Rao bounds of the problem it
solves: the extrinsic with the clock offset known, and with the offset an unknown as well.

Each trial makes a second sensor from a real trajectory (EuRoC V1_02, TUM fr2_desk, KITTI 00
in ../shared/data/evo_testdata): 200 poses at 5 Hz (the real pose nearest each instant),
a random extrinsic X = a_from_b per trial, per-step noise 0.1 deg / 5 mm on both sensors
(`R Exp(phi)`, `t + rho`), and each trajectory the chain of its noisy measured motions (a
random walk, as odometry is). b's stamps are b's clock: `--offset-ms` puts b's clock late.

The bounds are computed here, independently of the Rust code, from the Fisher information of
the consecutive-motion model. For the unknown offset, b's motion over a's interval is taken at
the shifted times on b's true trajectory (interpolated on SE(3) between its poses) and the
residual's derivative with respect to the offset is a seventh column; the bound of the
extrinsic is the 6x6 block of the inverse of the 7x7 information. On KITTI's planar drive the
bound covers only the five directions the motion determines and errors are projected on them.

Printed per case: each estimator's RMSE, its ratio to the known-offset bound and to the
unknown-offset bound, and the stated covariance's honesty (mean NEES over 6, share of trials
inside the 3-sigma ellipsoid, i.e. NEES under chi-square(6)'s 0.9973 quantile).

    bench/.venv/bin/python bench/handeye_bound.py --trials 100
    bench/.venv/bin/python bench/handeye_bound.py --trials 30 --case tum --flags "--time-offset 0"
"""
import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile

import numpy as np
from scipy.spatial.transform import Rotation, Slerp
from scipy.stats import chi2

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(ROOT, "..", "shared", "data", "evo_testdata")
BIN = os.environ.get("LIDARCAL_BIN", os.path.join(ROOT, "target", "release", "lidarcal"))
POSES = int(os.environ.get("HB_POSES", 200))
RATE_HZ = float(os.environ.get("HB_RATE", 5.0))
LEVER_M = float(os.environ.get("HB_LEVER", 0.3))
ROT_STD = np.deg2rad(0.1)
TRANS_STD = 0.005


def hat(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def read_tum(path):
    d = np.loadtxt(path, comments="#")
    return d[:, 0], [pose(Rotation.from_quat(r[4:8]).as_matrix(), r[1:4]) for r in d]


def read_euroc(path):
    d = np.loadtxt(path, delimiter=",", comments="#")
    return d[:, 0] * 1e-9, [pose(Rotation.from_quat(np.r_[r[5:8], r[4]]).as_matrix(), r[1:4]) for r in d]


def read_kitti(path, times):
    d = np.loadtxt(path)
    return np.loadtxt(times), [np.vstack([r.reshape(3, 4), [0, 0, 0, 1]]) for r in d]


def resample(t, poses, n=200, rate=5.0):
    target = t[0] + np.arange(n) / rate
    idx = [int(np.argmin(np.abs(t - s))) for s in target]
    base = np.linalg.inv(poses[idx[0]])
    return target, [base @ poses[i] for i in idx]


def random_extrinsic(rng):
    return pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(0, LEVER_M, 3))


def make_trial(poses, X, rng):
    Xi = np.linalg.inv(X)
    a_abs, b_abs, b_true = [np.eye(4)], [np.eye(4)], [np.eye(4)]
    for k in range(len(poses) - 1):
        A = np.linalg.inv(poses[k]) @ poses[k + 1]
        B = Xi @ A @ X
        b_true.append(b_true[-1] @ B)
        for M, out in ((A, a_abs), (B, b_abs)):
            R = M[:3, :3] @ Rotation.from_rotvec(rng.normal(0, ROT_STD, 3)).as_matrix()
            tt = M[:3, 3] + rng.normal(0, TRANS_STD, 3)
            out.append(out[-1] @ pose(R, tt))
    return a_abs, b_abs, b_true


def interpolate(times, poses, s):
    """SE(3) pose at time s between the poses (rotation slerp, translation linear)."""
    k = int(np.clip(np.searchsorted(times, s) - 1, 0, len(times) - 2))
    u = (s - times[k]) / (times[k + 1] - times[k])
    R0, R1 = poses[k][:3, :3], poses[k + 1][:3, :3]
    dr = Rotation.from_matrix(R0.T @ R1).as_rotvec()
    R = R0 @ Rotation.from_rotvec(u * dr).as_matrix()
    t = (1 - u) * poses[k][:3, 3] + u * poses[k + 1][:3, 3]
    return pose(R, t)


def residual(A, B, X):
    RA, tA, RB, tB = A[:3, :3], A[:3, 3], B[:3, :3], B[:3, 3]
    RX, tX = X[:3, :3], X[:3, 3]
    r_t = RA @ tX + tA - RX @ tB - tX
    r_r = Rotation.from_matrix(RA @ RX @ RB.T @ RX.T).as_rotvec()
    return np.r_[r_t, r_r]


def fisher(times, a_true, b_true, X, h=1e-4):
    """7x7 information of (X, offset): x y z rx ry rz (right perturbation of X), offset [s]."""
    S = np.diag([TRANS_STD**2] * 3 + [ROT_STD**2] * 3)
    XR, XT = X[:3, :3], X[:3, 3]
    info = np.zeros((7, 7))
    inner = (times[0] + 2 * h, times[-1] - 2 * h)
    for k in range(len(times) - 1):
        A = np.linalg.inv(a_true[k]) @ a_true[k + 1]
        B = np.linalg.inv(b_true[k]) @ b_true[k + 1]
        RA, RB, tB = A[:3, :3], B[:3, :3], B[:3, 3]
        J = np.zeros((6, 7))
        J[:3, :3] = (RA - np.eye(3)) @ XR
        J[:3, 3:6] = XR @ hat(tB)
        J[3:, 3:6] = RA @ XR @ (np.eye(3) - RB.T)
        t0, t1 = times[k], times[k + 1]
        if inner[0] <= t0 and t1 <= inner[1]:
            def b_motion(d):
                return np.linalg.inv(interpolate(times, b_true, t0 + d)) @ interpolate(times, b_true, t1 + d)
            J[:, 6] = (residual(A, b_motion(h), X) - residual(A, b_motion(-h), X)) / (2 * h)
        Ja = np.zeros((6, 6))
        Ja[:3, :3] = RA
        Ja[:3, 3:] = -RA @ hat(XT)
        Ja[3:, 3:] = RA
        Jb = np.zeros((6, 6))
        Jb[:3, :3] = -XR @ RB
        Jb[3:, 3:] = -RA @ XR
        C = Ja @ S @ Ja.T + Jb @ S @ Jb.T
        info += J.T @ np.linalg.solve(C, J)
    return info


def textbook_ml(times, a_abs, b_abs, X0, basis, iterations=8):
    """The weighted maximum-likelihood estimate with the offset known and the true noise
    (Gauss-Newton on the right perturbation from the truth over consecutive motions): what the
    bound is reached by, for a reference row."""
    S = np.diag([TRANS_STD**2] * 3 + [ROT_STD**2] * 3)
    X = X0.copy()
    motions = [(np.linalg.inv(a_abs[k]) @ a_abs[k + 1], np.linalg.inv(b_abs[k]) @ b_abs[k + 1]) for k in range(len(a_abs) - 1)]
    for _ in range(iterations):
        XR, XT = X[:3, :3], X[:3, 3]
        H, g = np.zeros((6, 6)), np.zeros(6)
        for A, B in motions:
            RA, RB, tB = A[:3, :3], B[:3, :3], B[:3, 3]
            J = np.zeros((6, 6))
            J[:3, :3] = (RA - np.eye(3)) @ XR
            J[:3, 3:] = XR @ hat(tB)
            J[3:, 3:] = RA @ XR @ (np.eye(3) - RB.T)
            Ja = np.zeros((6, 6))
            Ja[:3, :3], Ja[:3, 3:], Ja[3:, 3:] = RA, -RA @ hat(XT), RA
            Jb = np.zeros((6, 6))
            Jb[:3, :3], Jb[3:, 3:] = -XR @ RB, -RA @ XR
            W = np.linalg.inv(Ja @ S @ Ja.T + Jb @ S @ Jb.T)
            r = residual(A, B, X)
            H += J.T @ W @ J
            g += J.T @ W @ r
        d = -basis @ np.linalg.solve(basis.T @ H @ basis, basis.T @ g)
        X = X @ pose(Rotation.from_rotvec(d[3:]).as_matrix(), d[:3])
    return X


def bounds(info, basis):
    """(rot, trans) RMSE bounds on `basis`, offset known and offset unknown."""
    known = basis @ np.linalg.inv(basis.T @ info[:6, :6] @ basis) @ basis.T
    b7 = np.zeros((7, basis.shape[1] + 1))
    b7[:6, :-1], b7[6, -1] = basis, 1.0
    unknown = (b7 @ np.linalg.inv(b7.T @ info @ b7) @ b7.T)[:6, :6]
    tr = lambda C: (np.sqrt(np.trace(C[3:, 3:])), np.sqrt(np.trace(C[:3, :3])))
    return tr(known), tr(unknown), np.sqrt(np.linalg.inv(info)[6, 6])


def error_vector(X, R, t):
    e_rot = Rotation.from_matrix(X[:3, :3].T @ R).as_rotvec()
    e_trans = X[:3, :3].T @ (t - X[:3, 3])
    return np.r_[e_trans, e_rot]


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


def run_lidarcal(tmp, times, a_abs, b_abs, offset_s, with_cov, flags):
    pa, pb = os.path.join(tmp, "a.tum"), os.path.join(tmp, "b.tum")
    tb = times + offset_s
    write_tum(pa, times, a_abs)
    write_tum(pb, tb, b_abs)
    cmd = [BIN, "handeye", "--a", pa, "--b", pb, "--json"] + flags
    if with_cov:
        ca, cb = os.path.join(tmp, "a.cov"), os.path.join(tmp, "b.cov")
        write_cov(ca, times)
        write_cov(cb, tb)
        cmd += ["--cov-a", ca, "--cov-b", cb]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        return None, out.stderr.strip().splitlines()[-1] if out.stderr else "failed"
    return json.loads(out.stdout), None


def cases(selected):
    if not os.path.isdir(DATA):
        print(f"SKIPPED: {DATA} not found (the real trajectories)", file=sys.stderr)
        sys.exit(0)
    all_cases = {
        "euroc": ("EuRoC V1_02", lambda: read_euroc(os.path.join(DATA, "V102_groundtruth.csv")), False),
        "tum": ("TUM fr2_desk", lambda: read_tum(os.path.join(DATA, "fr2_desk_groundtruth.txt")), False),
        "kitti": ("KITTI 00 (planar)", lambda: read_kitti(os.path.join(DATA, "KITTI_00_gt.txt"), os.path.join(DATA, "KITTI_00_gt_times.txt")), True),
    }
    for key in selected:
        name, load, planar = all_cases[key]
        yield name, resample(*load(), n=POSES, rate=RATE_HZ), planar


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--case", action="append", choices=["euroc", "tum", "kitti"])
    ap.add_argument("--cov", choices=["both", "with", "without"], default="both")
    ap.add_argument("--flags", default="", help="extra flags of lidarcal handeye, quoted")
    ap.add_argument("--offset-ms", type=float, default=0.0, help="b's clock this late")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--verbose", action="store_true", help="a line per trial")
    ap.add_argument("--keep", help="keep each trial's files in this folder (trial_N/)")
    args = ap.parse_args()
    flags = shlex.split(args.flags)
    covs = {"both": (True, False), "with": (True,), "without": (False,)}[args.cov]
    q3 = chi2.ppf(0.9973, 6)
    print(f"# {args.trials} trials per case; noise 0.1 deg / 5 mm per step; 200 poses at 5 Hz; "
          f"b's clock {args.offset_ms:g} ms late; flags: {args.flags or '(defaults)'}")
    print(f"{'case':18s} {'row':14s} {'rot[deg]':>9s} {'trans[mm]':>9s} {'rot/known':>9s} {'rot/unkn':>8s} "
          f"{'tr/known':>8s} {'tr/unkn':>8s} {'NEES/6':>7s} {'in 3sig':>7s} {'offset ms':>9s}  note")
    for name, (times, poses), planar in cases(args.case or ["euroc", "tum", "kitti"]):
        rng = np.random.default_rng(args.seed)
        b_known, b_unknown, b_offset = np.zeros(2), np.zeros(2), 0.0
        textbook = np.zeros(2)
        sums = {c: np.zeros(2) for c in covs}
        nees = {c: [] for c in covs}
        offsets = {c: [] for c in covs}
        failures = {c: [] for c in covs}
        spans = {c: [] for c in covs}
        for _ in range(args.trials):
            X = random_extrinsic(rng)
            a_abs, b_abs, b_true = make_trial(poses, X, rng)
            info = fisher(times, poses, b_true, X)
            basis = np.eye(6)
            if planar:
                w, v = np.linalg.eigh(info[:6, :6])
                basis = v[:, 1:]
            k, u, o = bounds(info, basis)
            b_known += np.square(k)
            b_unknown += np.square(u)
            b_offset += o * o
            Xt = textbook_ml(times, a_abs, b_abs, X, basis)
            e = error_vector(X, Xt[:3, :3], Xt[:3, 3])
            p = basis @ (basis.T @ e)
            textbook += [p[3:] @ p[3:], p[:3] @ p[:3]]
            with tempfile.TemporaryDirectory() as tmp:
                if args.keep:
                    tmp = os.path.join(args.keep, f"{name.split()[0].lower()}_{_}")
                    os.makedirs(tmp, exist_ok=True)
                    np.savetxt(os.path.join(tmp, "truth.txt"), X)
                for c in covs:
                    r, err = run_lidarcal(tmp, times, a_abs, b_abs, args.offset_ms * 1e-3, c, flags)
                    if r is None:
                        failures[c].append(err)
                        continue
                    R = Rotation.from_quat(r["rotation_xyzw"]).as_matrix()
                    e = error_vector(X, R, np.array(r["translation_m"]))
                    p = basis @ (basis.T @ e)
                    sums[c] += [p[3:] @ p[3:], p[:3] @ p[:3]]
                    spans[c].append(r.get("pair_interval_s", 0.0))
                    offsets[c].append(r.get("time_offset_s", 0.0) * 1e3 - args.offset_ms)
                    if not planar:
                        C = np.array(r["covariance"])
                        nees[c].append(e @ np.linalg.solve(C, e))
                        if args.verbose:
                            print(f"  trial {_} cov {c}: NEES {nees[c][-1]:.1f} span {spans[c][-1]} offset {offsets[c][-1]:.2f} ms err {np.rad2deg(np.linalg.norm(e[3:])):.3f} deg {np.linalg.norm(e[:3])*1e3:.1f} mm")
        n = args.trials
        bk, bu = np.sqrt(b_known / n), np.sqrt(b_unknown / n)
        note = "observable directions only" if planar else ""
        print(f"{name:18s} {'bound known':14s} {np.rad2deg(bk[0]):9.4f} {bk[1]*1e3:9.2f} {'':>9s} {'':>8s} {'':>8s} {'':>8s} {'':>7s} {'':>7s} {'':>9s}  {note}")
        print(f"{name:18s} {'bound unknown':14s} {np.rad2deg(bu[0]):9.4f} {bu[1]*1e3:9.2f} {bu[0]/bk[0]:9.3f} {'':>8s} {bu[1]/bk[1]:8.3f} {'':>8s} {'':>7s} {'':>7s} {np.sqrt(b_offset/n)*1e3:9.2f}  offset's own bound")
        tb = np.sqrt(textbook / n)
        print(f"{name:18s} {'textbook ML':14s} {np.rad2deg(tb[0]):9.4f} {tb[1]*1e3:9.2f} {tb[0]/bk[0]:9.3f} {tb[0]/bu[0]:8.3f} {tb[1]/bk[1]:8.3f} {tb[1]/bu[1]:8.3f} {'':>7s} {'':>7s} {'':>9s}  offset known, true noise, consecutive motions")
        for c in covs:
            m = n - len(failures[c])
            row = "lidarcal" + (" +cov" if c else "")
            if m == 0:
                print(f"{name:18s} {row:14s} all {n} failed: {failures[c][0]}")
                continue
            rm = np.sqrt(sums[c] / m)
            ne = np.array(nees[c])
            ns = f"{ne.mean()/6:7.2f} {np.mean(ne < q3)*100:6.0f}%" if len(ne) else f"{'':>7s} {'':>7s}"
            off = np.sqrt(np.mean(np.square(offsets[c])))
            fail = f"{len(failures[c])} failed: {failures[c][0][:80]}" if failures[c] else ""
            print(f"{name:18s} {row:14s} {np.rad2deg(rm[0]):9.4f} {rm[1]*1e3:9.2f} {rm[0]/bk[0]:9.3f} {rm[0]/bu[0]:8.3f} "
                  f"{rm[1]/bk[1]:8.3f} {rm[1]/bu[1]:8.3f} {ns} {off:9.2f}  span {np.median(spans[c]):.1f} s {fail}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Run `lidarcal demo` on seeds 1..N (default 10) and tabulate, per seed, the hand-eye error
against the truth with and without the motion covariances, both lidars' odometry drift and
their median motion standard deviations. Answers the simulator issue's question: is the
weighted estimate at least as accurate as the unweighted one, and are the partly occluded
lidar's motion covariances larger? Also the NEES of the weighted estimate under the covariance it
states (is "how sure we are" honest?). Usage: bench/demo_seeds.py [N] (after cargo build
--release).
"""
import json
import math
import os
import re
import subprocess
import sys
import tempfile

BIN = os.environ.get("LIDARCAL_BIN", "target/release/lidarcal")


def after(line, key):
    return float(re.search(re.escape(key) + r"\s*(-?[0-9.]+)", line).group(1))


def quat_mul(a, b):
    (x1, y1, z1, w1), (x2, y2, z2, w2) = a, b
    return (w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2)


def rotate(q, v):
    x, y, z, w = q
    p = quat_mul(quat_mul(q, (v[0], v[1], v[2], 0.0)), (-x, -y, -z, w))
    return p[:3]


def solve(a, b):
    """Gaussian elimination with partial pivoting: a x = b (6x6)."""
    n = len(b)
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(m[r][c]))
        m[c], m[p] = m[p], m[c]
        for r in range(c + 1, n):
            f = m[r][c] / m[c][c]
            for k in range(c, n + 1):
                m[r][k] -= f * m[c][k]
    x = [0.0] * n
    for r in reversed(range(n)):
        x[r] = (m[r][n] - sum(m[r][k] * x[k] for k in range(r + 1, n))) / m[r][r]
    return x


def nees(result_path, truth_path):
    """Squared Mahalanobis error of the estimate against the truth under its stated covariance
    (right perturbation x y z rx ry rz; small-angle rotation error)."""
    r = json.load(open(result_path))
    t = json.load(open(truth_path))["lidars"][1]["extrinsic"]
    qt, qe = t["rotation_xyzw"], r["rotation_xyzw"]
    inv_t = (-qt[0], -qt[1], -qt[2], qt[3])
    dq = quat_mul(inv_t, qe)
    sign = 1.0 if dq[3] >= 0 else -1.0
    rot = [2.0 * sign * c for c in dq[:3]]
    dt = [e - g for e, g in zip(r["translation_m"], t["translation_m"])]
    trans = rotate(inv_t, dt)  # the translation error in the true child frame
    e = list(trans) + rot
    return sum(a * b for a, b in zip(e, solve(r["covariance"], e)))


def run(seed):
    with tempfile.TemporaryDirectory() as out:
        text = subprocess.run([BIN, "demo", "--seed", str(seed), "--out", out, "--quiet"],
                              check=True, capture_output=True, text=True).stdout
        stated = nees(os.path.join(out, "result.json"), os.path.join(out, "sim", "truth.json"))
    line = lambda key: next(l for l in text.splitlines() if key in l)
    w, u = line("weighted by the covariances"), line("unweighted  ")
    med = line("median motion std:")
    return {
        "w_rot": after(w, "rotation"), "w_cm": after(w, "translation"),
        "u_rot": after(u, "rotation"), "u_cm": after(u, "translation"),
        "drift_a": after(line("  lidar_a "), "drift"), "drift_b": after(line("  lidar_b "), "drift"),
        "std_a": after(med, "lidar_a"), "std_b": after(med, "lidar_b"),
        "nees": stated,
    }


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    print("seed  weighted deg / cm   unweighted deg / cm   drift a / b [%]   median std a / b [mm]"
          "   NEES")
    rows = []
    for seed in range(1, n + 1):
        r = run(seed)
        rows.append(r)
        print(f"{seed:4d}  {r['w_rot']:7.3f} / {r['w_cm']:5.2f}     {r['u_rot']:7.3f} / {r['u_cm']:5.2f}"
              f"       {r['drift_a']:4.2f} / {r['drift_b']:4.2f}       {r['std_a']:5.2f} / {r['std_b']:5.2f}"
              f"   {r['nees']:6.1f}", flush=True)
    med = lambda k: sorted(r[k] for r in rows)[len(rows) // 2]
    better = sum(r["w_cm"] <= r["u_cm"] and r["w_rot"] <= r["u_rot"] for r in rows)
    better_t = sum(r["w_cm"] <= r["u_cm"] for r in rows)
    larger = sum(r["std_b"] > r["std_a"] for r in rows)
    print(f"median weighted {med('w_rot'):.3f} deg / {med('w_cm'):.2f} cm, unweighted "
          f"{med('u_rot'):.3f} deg / {med('u_cm'):.2f} cm")
    print(f"weighted at least as accurate in translation on {better_t} of {n} seeds, "
          f"in both rotation and translation on {better} of {n}")
    print(f"worst weighted {max(r['w_rot'] for r in rows):.3f} deg / {max(r['w_cm'] for r in rows):.2f} cm; "
          f"worst drift {max(max(r['drift_a'], r['drift_b']) for r in rows):.2f}%")
    print(f"occluded lidar_b's median motion std larger than lidar_a's on {larger} of {n} seeds")
    rms = lambda k: math.sqrt(sum(r[k] ** 2 for r in rows) / len(rows))
    print(f"RMS over the seeds: weighted {rms('w_rot'):.3f} deg / {rms('w_cm'):.2f} cm, unweighted "
          f"{rms('u_rot'):.3f} deg / {rms('u_cm'):.2f} cm")
    print(f"NEES of the weighted estimate under its stated covariance (6 expected): median "
          f"{med('nees'):.1f}, mean {sum(r['nees'] for r in rows) / len(rows):.1f}")


if __name__ == "__main__":
    main()

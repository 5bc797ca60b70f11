#!/usr/bin/env python3
"""Calibrate a simulated three-lidar rig on many seeds and tabulate, per seed and lidar, the
extrinsic's error against the truth, the clock offset's error, and the 7-dimensional NEES of the
truth under the stated covariance (x y z rx ry rz dt), for the joint estimate and for the pairwise
one against the reference; plus the loop error of the pairwise estimates.

  bench/rig_seeds.py [--seeds A-B] [--profile P --duration S] [--world W] [--refine]
                     [--defaults] [--config-extra TOML] [--keep DIR [--keep-scans]]
  bench/rig_seeds.py --seeds A-B --from DIR
  bench/rig_seeds.py --seeds A-B --profile P --sim-from DIR [--config-extra TOML]


Without --profile it runs `lidarcal demo --seed N` (60 s, legged, the demo's rig). With it,
`lidarcal simulate` then `lidarcal calibrate` on the scan folders with the demo's config
(underground odometry voxels, 3 s pairs), or with `--defaults` every default (the odometry fitted
to the scene, the pair span chosen from the data). LIDARCAL_BIN picks the binary (default
target/release/lidarcal; copy it elsewhere if you rebuild meanwhile). --keep DIR keeps each
seed's output in DIR/seed_N; --from DIR calibrates again from the trajectories and covariance
files kept there with the config kept there (seconds per seed instead of the odometry's
minutes: for changes after odometry); --sim-from DIR calibrates the scans a --keep-scans run kept
there, with the config given now (the same scans under two configs).
"""
import argparse
import json
import math
import os
import shutil
import subprocess
import tempfile

BIN = os.environ.get("LIDARCAL_BIN", "target/release/lidarcal")
CHI2_7_9973 = 21.85  # chi-square quantile, 7 degrees of freedom, 99.73%

CONFIG = """[odometry]
map_voxel_m = 0.5
scan_voxel_m = 0.3
coarse_voxel_m = 2.0
covariance_floor_deg = 0.04
covariance_inflation = 6.75
fit_to_scene = false
[pairs]
interval_s = 3.0
step_errors = "map"
"""


def quat_mul(a, b):
    (x1, y1, z1, w1), (x2, y2, z2, w2) = a, b
    return (w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2)


def rotate(q, v):
    x, y, z, w = q
    return quat_mul(quat_mul(q, (v[0], v[1], v[2], 0.0)), (-x, -y, -z, w))[:3]


def solve(a, b):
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


def error(r, t):
    """Right-perturbation error [rho; phi] of result r against truth t, and the offset's."""
    qt, qe = t["rotation_xyzw"], r["rotation_xyzw"]
    inv_t = (-qt[0], -qt[1], -qt[2], qt[3])
    dq = quat_mul(inv_t, qe)
    sign = 1.0 if dq[3] >= 0 else -1.0
    s = math.sqrt(sum(c * c for c in dq[:3]))
    angle = 2.0 * math.atan2(s, abs(dq[3]))
    rot = [sign * angle * c / s if s > 0 else 0.0 for c in dq[:3]]
    trans = rotate(inv_t, [e - g for e, g in zip(r["translation_m"], t["translation_m"])])
    return list(trans) + rot, r["time_offset_s"] - t["time_offset_s"]


def nees(r, t):
    e, dt = error(r, t)
    v = e + [dt]
    return sum(a * b for a, b in zip(v, solve(r["covariance_with_time"], v)))


def recalibrate(seed, kept, out):
    """`lidarcal calibrate` on the trajectories kept in kept/seed_N; returns the results dir."""
    src = os.path.join(kept, f"seed_{seed}")
    truth = json.load(open(os.path.join(src, "sim", "truth.json")))
    if os.path.isdir(os.path.join(src, "res")):  # a --profile run keeps calibrate's DIR there
        src = os.path.join(src, "res")
    cmd = [BIN, "calibrate", "--config", os.path.join(src, "config.toml"), "--out",
           os.path.join(out, "res"), "--quiet"]
    for l in truth["lidars"]:
        name = l["name"]
        cmd += ["--lidar", f"{name}={os.path.join(src, name + '.tum')}",
                "--cov", f"{name}={os.path.join(src, name + '.cov')}"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        print(f"  {seed} calibrate refused (exit {done.returncode}): {done.stderr.strip()[-1500:]}", flush=True)
        return None
    return os.path.join(out, "res")


def run(seed, args):
    with tempfile.TemporaryDirectory() as scratch:
        out = os.path.join(args.keep, f"seed_{seed}") if args.keep else scratch
        os.makedirs(out, exist_ok=True)
        if args.from_:
            sim = os.path.join(args.from_, f"seed_{seed}", "sim")
            res = recalibrate(seed, args.from_, scratch)
            if res is None:
                return []
        elif args.profile is None:
            subprocess.run([BIN, "demo", "--seed", str(seed), "--out", out, "--quiet"],
                           check=True, capture_output=True, text=True)
            sim = os.path.join(out, "sim")
            res = out
        else:
            if args.sim_from:
                sim = os.path.join(args.sim_from, f"seed_{seed}", "sim")
            else:
                sim = os.path.join(out, "sim")
                subprocess.run([BIN, "simulate", "--out", sim, "--seed", str(seed), "--profile",
                                args.profile, "--duration", str(args.duration), "--world",
                                args.world], check=True, capture_output=True, text=True)
            cfg = os.path.join(out, "calib.toml")
            extra = args.config_extra.replace("\\n", "\n")
            odometry_extra = args.odometry_extra.replace("\\n", "\n")
            config = CONFIG.replace("[pairs]", odometry_extra + "\n[pairs]") if odometry_extra else CONFIG
            if args.defaults:
                config = (f"[odometry]\n{odometry_extra}\n" if odometry_extra else "")
            open(cfg, "w").write(config + ("[refine]\nenabled = true\n" if args.refine else "") + extra)
            truth = json.load(open(os.path.join(sim, "truth.json")))
            cmd = [BIN, "calibrate", "--config", cfg, "--out", os.path.join(out, "res"), "--quiet"]
            for l in truth["lidars"]:
                cmd += ["--lidar", f"{l['name']}={os.path.join(sim, l['scans'])}"]
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0:
                # A refusal is a result too: say what it said, and go on with the next seed.
                print(f"  {seed} calibrate refused (exit {done.returncode}): {done.stderr.strip()[-1500:]}", flush=True)
                return []
            res = os.path.join(out, "res")
            if args.keep and not args.keep_scans and not args.sim_from:
                # The scans are 1 GB per lidar-minute: keep the truth and the results only.
                for l in truth["lidars"]:
                    shutil.rmtree(os.path.join(sim, l["scans"]), ignore_errors=True)
        truth = {l["name"]: l["extrinsic"] for l in json.load(open(os.path.join(sim, "truth.json")))["lidars"]}
        all_ = json.load(open(os.path.join(res, "results.json")))
    rows = []
    ref = all_["reference"]
    pairwise = {(p["parent_frame"], p["child_frame"]): p for p in all_["pairwise"]}
    for r in all_["results"]:
        t = truth[r["child_frame"]]
        p = pairwise[(ref, r["child_frame"])]
        e, dt = error(r, t)
        cov = r["covariance_with_time"]
        z = [v / math.sqrt(cov[k][k]) for k, v in enumerate(e + [dt])]
        rows.append({
            "z": z,
            "lidar": r["child_frame"],
            "rot_deg": math.degrees(math.sqrt(sum(x * x for x in e[3:]))),
            "cm": 100 * math.sqrt(sum(x * x for x in e[:3])),
            "dt_ms": 1e3 * dt,
            "std_ms": 1e3 * r["time_offset_std_s"],
            "nees": nees(r, t),
            "nees_pair": nees(p, t),
            "undetermined": [d["label"] for d in r["observability"]["unobservable"]],
        })
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--profile")
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--world", default="tunnel")
    ap.add_argument("--keep", help="keep each seed's output in KEEP/seed_N")
    ap.add_argument("--refine", action="store_true",
                    help="with --profile, turn calibrate's map refinement on ([refine] enabled)")
    ap.add_argument("--defaults", action="store_true",
                    help="with --profile: calibrate with every default (what a user gets), not the demo's config")
    ap.add_argument("--config-extra", default="",
                    help="TOML appended to the calibrate config (sections after the ones above)")
    ap.add_argument("--odometry-extra", default="",
                    help="TOML keys added to the config's [odometry] section")
    ap.add_argument("--keep-scans", action="store_true",
                    help="with --keep and --profile, keep the simulated scans too (1 GB per lidar-minute)")
    ap.add_argument("--sim-from", help="with --profile, calibrate the scans a --keep-scans run "
                    "kept there (SIM_FROM/seed_N/sim) instead of simulating")
    ap.add_argument("--from", dest="from_", help="calibrate again from what --keep kept there")
    args = ap.parse_args()
    a, b = (int(x) for x in args.seeds.split("-"))
    what = "demo (60 s legged)" if args.profile is None else f"{args.profile}, {args.duration} s, {args.world}"
    if args.from_:
        what = f"calibrated again from {args.from_}"
    print(f"# {what}; seeds {a}-{b}")
    print("seed lidar     rot deg    cm   offset err ms (std)   NEES7 joint / pairwise   z x y z rx ry rz dt   undetermined")
    allrows = []
    for seed in range(a, b + 1):
        for r in run(seed, args):
            allrows.append(r)
            print(f"{seed:4d} {r['lidar']:8} {r['rot_deg']:8.3f} {r['cm']:6.2f}   {r['dt_ms']:+7.2f} ({r['std_ms']:.2f})"
                  f"          {r['nees']:6.1f} / {r['nees_pair']:6.1f}   {' '.join(f'{v:+.1f}' for v in r['z'])}"
                  f"   {','.join(r['undetermined'])}",
                  flush=True)
    n = len(allrows)
    if n == 0:
        print("no seed gave a result")
        return
    rms = lambda k: math.sqrt(sum(r[k] ** 2 for r in allrows) / n)
    med = lambda k: sorted(r[k] for r in allrows)[n // 2]
    mean = lambda k: sum(r[k] for r in allrows) / n
    inside = lambda k: sum(r[k] < CHI2_7_9973 for r in allrows)
    print(f"RMS rotation {rms('rot_deg'):.3f} deg, translation {rms('cm'):.2f} cm, offset {rms('dt_ms'):.2f} ms; "
          f"worst {max(r['rot_deg'] for r in allrows):.3f} deg / {max(r['cm'] for r in allrows):.2f} cm / "
          f"{max(abs(r['dt_ms']) for r in allrows):.2f} ms")
    for k, name in enumerate(["x", "y", "z", "rx", "ry", "rz", "dt"]):
        zs = [r["z"][k] for r in allrows]
        print(f"  z {name:2}: mean {sum(zs) / n:+.2f}, rms {math.sqrt(sum(v * v for v in zs) / n):.2f}, "
              f"positive on {sum(v > 0 for v in zs)} of {n}")
    print(f"NEES7 joint: median {med('nees'):.1f}, mean {mean('nees'):.1f}, inside 3 sigma {inside('nees')}/{n}; "
          f"pairwise: median {med('nees_pair'):.1f}, mean {mean('nees_pair'):.1f}, inside {inside('nees_pair')}/{n}")


if __name__ == "__main__":
    main()

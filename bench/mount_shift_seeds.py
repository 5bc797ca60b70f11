#!/usr/bin/env python3
"""A mount that moves, end to end on many seeds: `lidarcal simulate` (the demo's three-lidar rig)
knocks one lidar's mount (lidar_b on even seeds, lidar_c on odd) at a time drawn per seed in the
middle half of the run, by --rotation-deg about an axis drawn per seed or by --translation-m along
a direction drawn per seed; `lidarcal calibrate` runs on the scan folders with no config. Per seed
it prints whether the change was found, its time's error, the mounts before and after against
their truth (degrees, millimetres, and the 6-D NEES under the stated covariance), any change
reported on a lidar that did not move, and whether a clock jump was reported. With neither size
(or --jump-ms) it counts false changes instead. With --twice-from FILE (a run of this script
without a knock, on the same seeds) the knock is twice the smallest step that run stated it would
find, along the axis drawn (--twice-kind rotation or translation): the stated figure's honesty.

  bench/mount_shift_seeds.py [--seeds A-B] [--rotation-deg D | --translation-m M]
                             [--profile P] [--world W] [--duration S] [--jump-ms MS]
                             [--keep DIR] [--twice-from FILE --twice-kind rotation|translation]

LIDARCAL_BIN picks the binary (default target/release/lidarcal; copy it elsewhere if you rebuild
meanwhile).
"""
import argparse
import json
import math
import os
import random
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rig_seeds import error, solve  # noqa: E402

BIN = os.environ.get("LIDARCAL_BIN", "target/release/lidarcal")


def rpy_of_axis_angle(axis, angle):
    """Roll, pitch, yaw [deg] (R = Rz Ry Rx) of a rotation by `angle` [rad] about `axis`."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    v = 1 - c
    r = [[c + x * x * v, x * y * v - z * s, x * z * v + y * s],
         [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
         [z * x * v - y * s, z * y * v + x * s, c + z * z * v]]
    pitch = math.asin(max(-1.0, min(1.0, -r[2][0])))
    roll = math.atan2(r[2][1], r[2][2])
    yaw = math.atan2(r[1][0], r[0][0])
    return [math.degrees(roll), math.degrees(pitch), math.degrees(yaw)]


def unit(rng):
    while True:
        v = [rng.gauss(0, 1) for _ in range(3)]
        n = math.sqrt(sum(c * c for c in v))
        if n > 1e-3:
            return [c / n for c in v]


def quat_rotate_inverse(q, v):
    """R(q)^T v for a quaternion x y z w."""
    x, y, z, w = q
    return rotate((-x, -y, -z, w), v)


def rotate(q, v):
    x, y, z, w = q
    vx, vy, vz = v
    # v + 2 w (q x v) + 2 q x (q x v)
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    ccx, ccy, ccz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    return [vx + 2 * (w * cx + ccx), vy + 2 * (w * cy + ccy), vz + 2 * (w * cz + ccz)]


def stated(detectable, u):
    """The smallest step along the unit direction u that per-axis figures d state."""
    seen = sum((c / d) ** 2 for c, d in zip(u, detectable) if d)
    return 1.0 / math.sqrt(seen) if seen > 0 else None


def sim_config(seed, args, work):
    """The default config with the seed's knock (or clock jump) written into it."""
    text = subprocess.run([BIN, "simulate", "--print-config"], check=True, capture_output=True,
                          text=True).stdout
    rng = random.Random(seed)
    at = round(rng.uniform(0.25, 0.75) * args.duration, 2)
    moved = "lidar_b" if seed % 2 == 0 else "lidar_c"
    head, tail = text.split(f'name = "{moved}"', 1)
    knock = {}
    if args.twice_from:
        # Twice what the run without a knock stated, along an axis of the parent (lidar_a,
        # level at the robot's origin's orientation: the robot's axes).
        rows = [json.loads(l) for l in open(args.twice_from) if l.startswith("{")]
        row = next(r for r in rows if r["seed"] == seed)
        rot, trans = row["detectable"][moved]
        u = unit(rng)
        if args.twice_kind == "rotation":
            size = 2.0 * stated(rot, u)
            q = [float(v) for v in tail.split("rotation_xyzw = [", 1)[1].split("]", 1)[0].split(",")]
            axis = quat_rotate_inverse(q, u)
            knock["rpy"] = rpy_of_axis_angle(axis, math.radians(size))
            tail = tail.replace("mount_shift_rpy_deg = [0.0, 0.0, 0.0]",
                                f"mount_shift_at_s = {at}\nmount_shift_rpy_deg = {knock['rpy']}", 1)
        else:
            size = 2.0 * stated(trans, u)
            knock["t"] = [size * c for c in u]
            tail = tail.replace("mount_shift_translation_m = [0.0, 0.0, 0.0]",
                                f"mount_shift_at_s = {at}\nmount_shift_translation_m = {knock['t']}", 1)
        print(f"  seed {seed}: {moved} knocked by {size:.4f} ({args.twice_kind}) along {u} at {at} s",
              flush=True)
    elif args.rotation_deg:
        knock["rpy"] = rpy_of_axis_angle(unit(rng), math.radians(args.rotation_deg))
        tail = tail.replace("mount_shift_rpy_deg = [0.0, 0.0, 0.0]",
                            f"mount_shift_at_s = {at}\nmount_shift_rpy_deg = {knock['rpy']}", 1)
    elif args.translation_m:
        knock["t"] = [args.translation_m * c for c in unit(rng)]
        tail = tail.replace("mount_shift_translation_m = [0.0, 0.0, 0.0]",
                            f"mount_shift_at_s = {at}\nmount_shift_translation_m = {knock['t']}", 1)
    elif args.jump_ms:
        tail = tail.replace("clock_jump_ms = 0.0", f"clock_jump_ms = {args.jump_ms}", 1)
        tail = tail.replace("clock_jump_at_s = 0.0", f"clock_jump_at_s = {at}", 1)
    text = head + f'name = "{moved}"' + tail
    for key, value in [("seed", seed), ("duration_s", args.duration),
                       ("profile", f'"{args.profile}"'), ("world", f'"{args.world}"')]:
        lines = text.splitlines()
        for i, line in enumerate(lines):
            if line.startswith(f"{key} = "):
                lines[i] = f"{key} = {value}"
                break
        text = "\n".join(lines) + "\n"
    path = os.path.join(work, "sim.toml")
    with open(path, "w") as f:
        f.write(text)
    return path, at, moved


def nees6(r, t):
    e, _ = error(r, t)
    c = [row[:6] for row in r["covariance_with_time"][:6]]
    return sum(a * b for a, b in zip(e, solve(c, e)))


def errors(r, t):
    e, _ = error(r, t)
    return math.degrees(math.sqrt(sum(v * v for v in e[3:]))), 1e3 * math.sqrt(sum(v * v for v in e[:3]))


def one(seed, args):
    with tempfile.TemporaryDirectory() as scratch:
        work = os.path.join(args.keep, f"seed_{seed}") if args.keep else scratch
        os.makedirs(work, exist_ok=True)
        path, at, moved = sim_config(seed, args, work)
        sim = os.path.join(work, "sim")
        subprocess.run([BIN, "simulate", "--config", path, "--out", sim], check=True,
                       capture_output=True, text=True)
        truth = json.load(open(os.path.join(sim, "truth.json")))
        names = [l["name"] for l in truth["lidars"]]
        cmd = [BIN, "calibrate", "--out", os.path.join(work, "res"), "--quiet"]
        if args.calibrate_config:
            cmd += ["--config", args.calibrate_config]
        for n in names:
            cmd += ["--lidar", f"{n}={os.path.join(sim, n)}"]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            print(f"{seed}: calibrate failed: {done.stderr.strip()[-500:]}", flush=True)
            return None
        res = json.load(open(os.path.join(work, "res", "results.json")))
        log = open(os.path.join(work, "res", "log.txt")).read()
        windows_s = sum(float(l.split()[0]) for l in log.splitlines()
                        if l.strip().endswith("  windows"))
        after_odometry = sum(float(l.split()[0]) for l in log.splitlines()
                             if l[:10].strip() and not l.startswith(("#", "warning", "notice"))
                             and "motion of" not in l and not l.strip().endswith("  windows"))
        out = {"seed": seed, "at": at, "moved": moved, "windows_s": windows_s,
               "after_odometry_s": after_odometry, "false": [],
               "jump": any((r.get("clock_jump") or {}).get("estimated") or (r.get("clock_jump") or {}).get("shown")
                           for r in res["results"] + res["pairwise"])
               or "clock offset changes during" in log or "clock jumped" in log}
        w = {l["lidar"]: l for l in res["windows"]["lidars"]} if res.get("windows") else {}
        out["window_length_s"] = res["windows"]["length_s"] if res.get("windows") else None
        for r in res["results"]:
            name = r["child_frame"]
            tl = next(l for l in truth["lidars"] if l["name"] == name)
            change = r.get("mount_change")
            test = w.get(name, {}).get("test")
            if test:
                out.setdefault("detectable", {})[name] = (test["detectable_rotation_deg"],
                                                          test["detectable_translation_m"])
                out.setdefault("ratio", {})[name] = round(test["statistic"] / test["threshold"], 3)
            if name == moved and (args.rotation_deg or args.translation_m or args.twice_from):
                m = tl["mount"]
                before_t = dict(m["before_shift"], time_offset_s=tl["extrinsic"]["time_offset_s"])
                after_t = dict(m["after_shift"], time_offset_s=tl["extrinsic"]["time_offset_s"])
                out["found"] = change is not None
                if change:
                    out["at_err"] = change["at_s"] - at
                    out["range"] = change["at_range_s"]
                    out["before"] = errors(change["before"], before_t) + (nees6(change["before"], before_t),)
                    out["after"] = errors(r, after_t) + (nees6(r, after_t),)
                else:
                    out["after"] = errors(r, after_t) + (nees6(r, after_t),)
            elif change:
                out["false"].append(name)
            offsets = [x for x in log.splitlines() if "clock offset changed" in x]
            if offsets:
                out.setdefault("offset_changes", []).extend(offsets)
        return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--seeds", default="7001-7010")
    p.add_argument("--rotation-deg", type=float, default=0.0)
    p.add_argument("--translation-m", type=float, default=0.0)
    p.add_argument("--jump-ms", type=float, default=0.0)
    p.add_argument("--profile", default="legged")
    p.add_argument("--world", default="tunnel")
    p.add_argument("--duration", type=float, default=120.0)
    p.add_argument("--keep", help="keep each seed's simulation and results in KEEP/seed_N")
    p.add_argument("--calibrate-config", help="a config file for calibrate (its [refine], [window], ... sections)")
    p.add_argument("--twice-from", help="a run of this script without a knock on the same seeds")
    p.add_argument("--twice-kind", default="rotation", choices=["rotation", "translation"])
    args = p.parse_args()
    a, b = (int(v) for v in args.seeds.split("-"))
    rows = []
    for seed in range(a, b + 1):
        o = one(seed, args)
        if o is None:
            continue
        rows.append(o)
        print(json.dumps(o), flush=True)
    shifted = args.rotation_deg or args.translation_m or args.twice_from
    n = len(rows)
    if shifted:
        found = [r for r in rows if r.get("found")]
        timed = [r for r in found if abs(r["at_err"]) <= 5.0]
        ok = lambda r, k: r[k][0] <= 0.05 and r[k][1] <= 3.0 and r[k][2] <= 16.81  # chi2(6) 99%
        print(f"found {len(found)}/{n}; time within 5 s {len(timed)}/{n}; "
              f"before within 0.05 deg / 3 mm {sum(r[k][0] <= 0.05 and r[k][1] <= 3.0 for r in found for k in ['before'])}/{n}; "
              f"after {sum(r['after'][0] <= 0.05 and r['after'][1] <= 3.0 for r in found)}/{n}; "
              f"NEES (6-D) within chi2 99.73% (20.06): before {sum(r['before'][2] <= 20.06 for r in found)}, "
              f"after {sum(r['after'][2] <= 20.06 for r in found)}; "
              f"false changes on other lidars {sum(len(r['false']) for r in rows)}; "
              f"clock jumps reported {sum(r['jump'] for r in rows)}")
        _ = ok
    else:
        print(f"runs {n}; false mount changes {sum(len(r['false']) for r in rows)}; "
              f"runs with a clock jump reported {sum(r['jump'] for r in rows)}; "
              f"offset changes {sum(len(r.get('offset_changes', [])) for r in rows)}")
    if rows:
        ratios = sorted(r["windows_s"] / max(r["after_odometry_s"], 1e-9) for r in rows)
        print(f"windows' time against calibrate's after odometry: median {ratios[len(ratios) // 2]:.3f}, max {ratios[-1]:.3f}")


if __name__ == "__main__":
    main()

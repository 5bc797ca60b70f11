#!/usr/bin/env python3
"""A clock that jumps, end to end on many seeds: `lidarcal simulate` stamps lidar_b on a clock
that jumps (--jump-ms, at a time drawn per seed between 25% and 75% of the run) and `lidarcal
calibrate` runs on the two scan folders with no config. Per seed it prints whether the jump was
estimated, the jump's and the offset's (after the jump) errors in stated standard deviations,
whether the stated time range holds the truth, and the yaw error; --jump-ms 0 counts false
jumps instead.

  bench/clock_jump_seeds.py [--seeds A-B] [--jump-ms MS] [--duration S] [--profile P]

LIDARCAL_BIN picks the binary (default target/release/lidarcal; copy it elsewhere if you
rebuild meanwhile). Two VLP-16s in the simulated tunnel, as in `crates/cli/tests/cli_clock_jump.rs`.
"""
import argparse
import json
import math
import os
import random
import statistics
import subprocess
import tempfile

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
translation_m = [0.2, 0.0, 0.75]
rotation_xyzw = [0.0, 0.0, 0.0, 1.0]

[[lidar]]
name = "lidar_b"
model = "vlp16"
translation_m = [-0.3, 0.32, 0.75]
rotation_xyzw = [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]
clock_offset_s = 0.037
clock_jump_ms = {jump_ms}
clock_jump_at_s = {at}
"""


def yaw_deg(q):
    x, y, z, w = q
    return math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def one(seed, args, work):
    at = round(random.Random(seed).uniform(0.25, 0.75) * args.duration, 2)
    d = os.path.join(work, f"seed_{seed}")
    os.makedirs(d)
    cfg = os.path.join(d, "sim.toml")
    with open(cfg, "w") as f:
        f.write(SIM.format(seed=seed, duration=args.duration, profile=args.profile,
                           jump_ms=args.jump_ms, at=at))
    sim = os.path.join(d, "sim")
    subprocess.run([BIN, "simulate", "--out", sim, "--config", cfg], check=True,
                   stdout=subprocess.DEVNULL)
    truth = json.load(open(os.path.join(sim, "truth.json")))
    before = truth["lidars"][1]["extrinsic"]["time_offset_s"]
    after = before + args.jump_ms * 1e-3
    at_a = at + truth["lidars"][0]["clock_offset_s"]
    out = os.path.join(d, "res")
    p = subprocess.run([BIN, "calibrate", "--lidar", f"lidar_a={sim}/lidar_a", "--lidar",
                        f"lidar_b={sim}/lidar_b", "--out", out, "--quiet"],
                       capture_output=True, text=True)
    if p.returncode != 0:
        return dict(seed=seed, refused=p.stderr.strip().splitlines()[-1:])
    r = json.load(open(os.path.join(out, "result.json")))
    pw = json.load(open(os.path.join(out, "results.json")))["pairwise"][0]
    j = r.get("clock_jump") or {}
    est = bool(j.get("estimated"))
    size = j.get("size_ms", 0.0) if est else j.get("measured_ms", 0.0)
    z_jump = ((j.get("size_ms", 0.0) if est else 0.0) - args.jump_ms) / max(j.get("size_std_ms", 1e-9), 1e-9)
    in_range = est and j["at_range_s"][0] - 0.5 <= at_a <= j["at_range_s"][1] + 0.5
    # One constant offset (no jump seen) is judged against the nearer of the two sides.
    def z_off(res):
        v = res["time_offset_s"]
        t = after if est else min(max(v, min(before, after)), max(before, after))
        return (v - t) / res["time_offset_std_s"]
    rate = r.get("clock_rate") or {}
    return dict(seed=seed, at=at_a, estimated=est, size=size, std=j.get("size_std_ms"),
                found_at=j.get("at_s"), range=j.get("at_range_s"), z_jump=z_jump,
                in_range=in_range, z_offset=z_off(r), z_offset_motion=z_off(pw),
                rate_estimated=bool(rate.get("estimated")),
                yaw_err=yaw_deg(r["rotation_xyzw"]) - 90.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="1-8")
    ap.add_argument("--jump-ms", type=float, default=25.0)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--profile", default="legged")
    args = ap.parse_args()
    a, b = (int(v) for v in args.seeds.split("-"))
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for seed in range(a, b + 1):
            r = one(seed, args, work)
            rows.append(r)
            if "refused" in r:
                print(f"seed {seed:3d} refused: {r['refused']}", flush=True)
                continue
            rng = "-" if not r["range"] else f"[{r['range'][0]:.1f}, {r['range'][1]:.1f}]"
            print(f"seed {seed:3d} jump at {r['at']:6.2f} s: {'E' if r['estimated'] else 'T'} "
                  f"{r['size']:+7.2f} ± {r['std'] or 0:.2f} ms at {r['found_at'] or 0:6.2f} {rng:>16} "
                  f"z {r['z_jump']:+5.2f} in range {r['in_range']!s:5} | offset z {r['z_offset']:+5.2f} "
                  f"(motion {r['z_offset_motion']:+5.2f}) rate {'E' if r['rate_estimated'] else '-'} "
                  f"yaw {r['yaw_err']:+.3f} deg", flush=True)
    ok = [r for r in rows if "refused" not in r]
    est = [r for r in ok if r["estimated"]]
    print(f"\n{len(est)} of {len(ok)} estimated ({len(rows) - len(ok)} refused); "
          f"{sum(r['in_range'] for r in est)} of {len(est)} ranges hold the truth; "
          f"{sum(r['rate_estimated'] for r in ok)} rates estimated")
    if est:
        print(f"jump z rms {math.sqrt(statistics.mean(r['z_jump'] ** 2 for r in est)):.2f}, "
              f"max |z| {max(abs(r['z_jump']) for r in est):.2f}")
    if ok:
        print(f"offset z rms {math.sqrt(statistics.mean(r['z_offset'] ** 2 for r in ok)):.2f} "
              f"(motion only {math.sqrt(statistics.mean(r['z_offset_motion'] ** 2 for r in ok)):.2f}), "
              f"max |z| {max(abs(r['z_offset']) for r in ok):.2f}; "
              f"yaw error rms {math.sqrt(statistics.mean(r['yaw_err'] ** 2 for r in ok)):.3f} deg")


if __name__ == "__main__":
    main()

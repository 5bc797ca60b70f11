#!/usr/bin/env python3
"""`lidarcal calibrate` in a narrow drift, with the odometry's lengths fitted to the scene (the
default) and with `fit_to_scene = false`, on the same scans.

  LIDARCAL_BIN=<copy> bench/.venv/bin/python bench/narrow_calibrate.py [--seeds 11-24]
      [--duration 40] [--drift 1.3,2.6]

Each seed: `lidarcal simulate` writes the two VLP-16s of `odometry_tunnel.py`'s rig (lidar_b
37 ms late) in a tunnel of the given mean half-width and height, without the duct (in a low
drift it comes down to the lidars); `lidarcal calibrate` runs on both folders twice. Printed per
seed and both ways: lidar_b's rotation error [deg], translation error [mm] and clock offset error
[ms] against truth.json; then the RMS and worst of each.
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from odometry_tunnel import BIN, SIM  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

WAYS = (("fitted", ""), ("defaults", "[odometry]\nfit_to_scene = false\n"))


def errors(result, truth):
    t = truth["extrinsic"]
    rot = (Rotation.from_quat(t["rotation_xyzw"]).inv()
           * Rotation.from_quat(result["rotation_xyzw"])).magnitude()
    trans = np.linalg.norm(np.array(result["translation_m"]) - np.array(t["translation_m"]))
    return math.degrees(rot), 1e3 * trans, 1e3 * (result["time_offset_s"] - truth["clock_offset_s"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="11-24")
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--drift", default="1.3,2.6", metavar="HALF_WIDTH,HEIGHT")
    args = ap.parse_args()
    a, b = (int(x) for x in args.seeds.split("-"))
    hw, h = (float(x) for x in args.drift.split(","))
    section = f"tunnel_half_width_m = {hw}\ntunnel_height_m = {h}\ntunnel_duct_radius_m = 0.0\n"
    template = SIM.replace('world = "tunnel"\n', 'world = "tunnel"\n' + section)
    print(f"# legged {args.duration} s, drift {hw} x {h} m (half-width, height), two VLP-16; "
          f"seeds {a}-{b}; {BIN}")
    print("seed | " + " | ".join(f"{name}: rot deg  mm  offset ms" for name, _ in WAYS))
    table = {name: [] for name, _ in WAYS}
    for seed in range(a, b + 1):
        with tempfile.TemporaryDirectory() as tmp:
            cfg = os.path.join(tmp, "sim.toml")
            open(cfg, "w").write(template.format(seed=seed, duration=args.duration, profile="legged"))
            sim = os.path.join(tmp, "sim")
            subprocess.run([BIN, "simulate", "--config", cfg, "--out", sim], check=True,
                           capture_output=True)
            truth = next(x for x in json.load(open(os.path.join(sim, "truth.json")))["lidars"]
                         if x["name"] == "lidar_b")
            row = []
            for name, config in WAYS:
                out = os.path.join(tmp, name)
                extra = []
                if config:
                    path = os.path.join(tmp, f"{name}.toml")
                    open(path, "w").write(config)
                    extra = ["--config", path]
                subprocess.run([BIN, "calibrate", "--lidar", f"lidar_a={sim}/lidar_a", "--lidar",
                                f"lidar_b={sim}/lidar_b", "--out", out, *extra], check=True,
                               capture_output=True)
                e = errors(json.load(open(os.path.join(out, "result.json"))), truth)
                table[name].append(e)
                row.append(f"{e[0]:.3f} {e[1]:5.1f} {e[2]:+6.2f}")
            print(f"{seed:4d} | " + " | ".join(row), flush=True)
    for name, rows in table.items():
        r = np.abs(np.array(rows))
        rms = np.sqrt((r ** 2).mean(axis=0))
        print(f"{name:9s} RMS {rms[0]:.3f} deg / {rms[1]:.1f} mm / {rms[2]:.2f} ms; "
              f"worst {r[:, 0].max():.3f} / {r[:, 1].max():.1f} / {r[:, 2].max():.2f}")


if __name__ == "__main__":
    main()

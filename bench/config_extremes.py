#!/usr/bin/env python3
"""Does any configurable number, at the end of its range, make a demo-sized run crawl?

Runs `lidarcal demo --out DIR` once (the simulated rig and its default calibration), then
`lidarcal calibrate` on the demo's scan folders with the demo's effective config, and again
with each costly parameter set to its range's costly end (the ranges `--print-config`
states). It prints each run's CPU time (user + sys, which a loaded machine moves less than
wall time) and its ratio to the default's; a ratio above 10 fails.

    cargo build --release
    python3 bench/config_extremes.py [--bin target/release/lidarcal] [--keep DIR]
"""

import argparse
import resource
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

# (section, key, value): the costly end of each bound that changes the work.
EXTREMES = [
    ("odometry", "map_voxel_m", 0.05),
    ("odometry", "scan_voxel_m", 0.05),
    ("odometry", "k_neighbors", 64),
    ("odometry", "covariance_cell_m", 0.05),
    ("odometry", "max_points_per_voxel", 100),
    ("odometry", "max_iterations", 100),
    ("odometry", "initial_threshold_m", 50.0),
    ("odometry", "coarse_voxel_m", 0.1),
    ("odometry", "min_range_m", 0.0),
    ("time", "max_iterations", 50),
    ("time", "tolerance_s", 1e-9),
    ("pairs", "interval_s", 0.0),
    ("association", "max_gap_s", 60.0),
    ("handeye", "reweighting_rounds", 20),
    ("handeye", "min_rotation_deg", 0.0),
    ("handeye.consensus", "hypotheses", 4096),
    ("handeye.consensus", "score_subset", 5000),
    ("handeye.lm", "max_iterations", 1000),
    ("handeye.lm", "step_tolerance", 0.0),
    ("refine", "max_keyframes", 400),
    ("refine", "keyframe_interval_s", 0.01),
    ("refine", "window_s", 5.0),
    ("refine", "scan_voxel_m", 0.05),
    ("refine", "map_voxel_m", 0.05),
    ("refine", "covariance_cell_m", 0.05),
    ("refine", "max_correspondence_m", 5.0),
]


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(v)


def write_toml(table, path):
    """A config tree (sections of scalars and subsections) as TOML."""
    lines = []

    def section(name, t):
        scalars = {k: v for k, v in t.items() if not isinstance(v, dict)}
        if name:
            lines.append(f"[{name}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {toml_value(v)}")
        for k, v in t.items():
            if isinstance(v, dict):
                section(f"{name}.{k}" if name else k, v)

    section("", table)
    Path(path).write_text("\n".join(lines) + "\n")


def cpu_of(cmd):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run(cmd, capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return p, cpu


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/lidarcal")
    ap.add_argument("--keep", help="a folder for the demo run (default: a temp folder)")
    ap.add_argument("--only", help="run only the extremes whose key contains this")
    args = ap.parse_args()
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="lidarcal-extremes-"))
    demo = work / "demo"
    if not (demo / "config.toml").is_file():
        p = subprocess.run([args.bin, "demo", "--out", str(demo), "--quiet", "--force"],
                           capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit(f"the demo failed:\n{p.stdout}{p.stderr}")
    base = tomllib.loads((demo / "config.toml").read_text())
    lidars = sorted(d.name for d in (demo / "sim").iterdir() if (d / "timestamps.txt").is_file())
    flags = [f for n in lidars for f in ("--lidar", f"{n}={demo / 'sim' / n}")]

    def run(label, config):
        cfg = work / "c.toml"
        write_toml(config, cfg)
        out = work / "out"
        p, cpu = cpu_of([args.bin, "calibrate", *flags, "--config", str(cfg), "--out", str(out),
                         "--quiet", "--force"])
        ok = "ok" if p.returncode == 0 else "refused: " + p.stderr.strip().splitlines()[-1][:100]
        return cpu, ok

    base_cpu, ok = run("default", base)
    print(f"{'default (the demo config)':45s} {base_cpu:8.1f} s CPU  1.00x  {ok}")
    worst = 0.0
    for section, key, value in EXTREMES:
        if args.only and args.only not in key:
            continue
        config = tomllib.loads((demo / "config.toml").read_text())
        t = config
        for part in section.split("."):
            t = t.setdefault(part, {})
        t[key] = value
        cpu, ok = run(key, config)
        ratio = cpu / base_cpu
        worst = max(worst, ratio)
        print(f"{section + '.' + key + ' = ' + repr(value):45s} {cpu:8.1f} s CPU  {ratio:4.2f}x  {ok}",
              flush=True)
    print(f"worst: {worst:.2f}x the default's CPU time")
    if worst > 10.0:
        sys.exit("a value makes the run take more than 10x its default time")


if __name__ == "__main__":
    main()

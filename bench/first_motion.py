#!/usr/bin/env python3
"""The first motions of `lidarcal odometry` against the simulator's exact truth, with and without
the start-up stage (`odometry.startup_refine`), per lidar model and motion profile.

  python3 bench/first_motion.py [--models vlp16,hdl32,os1-64] [--profiles legged,handheld]
                                [--seeds 1-3] [--steps 5] [--modes false,true,true+key=value,kiss]

Each case: `lidarcal simulate` writes the two-lidar rig of `odometry_tunnel.py` (both lidars of
the given model) for 2 s; `lidarcal odometry --scans DIR` runs with no config and with
`startup_refine = true` (and `auto` when the build has it). Printed: the first motion's rotation
and translation error (the motion between the first two poses against the truth's at the same
instants) and the worst over the first `--steps` motions.
"""
import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np
from scipy.spatial.transform import Slerp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from odometry_tunnel import BIN, SIM, kiss_process, load_tum, truth_of  # noqa: E402


def step_errors(truth_path, est_path, offset, steps):
    tt, pt, rt = load_tum(truth_path)
    te, pe, re = load_tum(est_path)
    te = te - offset
    slerp = Slerp(tt, rt)
    out = []
    for i in range(1, min(len(te), steps + 1)):
        p0, p1 = (np.array([np.interp(t, tt, pt[:, k]) for k in range(3)]) for t in te[i - 1:i + 1])
        r0, r1 = slerp([te[i - 1], te[i]])
        true_r, true_t = r0.inv() * r1, r0.inv().apply(p1 - p0)
        est_r, est_t = re[i - 1].inv() * re[i], re[i - 1].inv().apply(pe[i] - pe[i - 1])
        d_r = true_r.inv() * est_r
        out.append((np.degrees(d_r.magnitude()), 100 * np.linalg.norm(est_t - true_t)))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="vlp16,hdl32,os1-64")
    ap.add_argument("--profiles", default="legged,handheld")
    ap.add_argument("--seeds", default="1-3")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--world", default="tunnel")
    ap.add_argument("--modes", default="false,true", help="values of startup_refine to run, each optionally followed by +key=value "
                    "odometry keys (true+startup_cell_m=0.8); kiss: KISS-ICP (with its deskewing)")
    args = ap.parse_args()
    a, b = (int(x) for x in args.seeds.split("-"))
    modes = args.modes.split(",")
    print(f"# lidarcal {BIN}; 2 s tunnel, two lidars; first motion / worst of first {args.steps}"
          f" (deg, cm) per startup_refine = {modes}")
    for model in args.models.split(","):
        for profile in args.profiles.split(","):
            for seed in range(a, b + 1):
                with tempfile.TemporaryDirectory() as tmp:
                    cfg = os.path.join(tmp, "sim.toml")
                    text = SIM.format(seed=seed, duration=2.0, profile=profile).replace('world = "tunnel"', f'world = "{args.world}"')
                    open(cfg, "w").write(text.replace('model = "vlp16"', f'model = "{model}"'))
                    sim = os.path.join(tmp, "sim")
                    subprocess.run([BIN, "simulate", "--config", cfg, "--out", sim], check=True,
                                   capture_output=True)
                    for lidar in ("lidar_a", "lidar_b"):
                        truth, offset = truth_of(sim, lidar)
                        cells = []
                        for mode in modes:
                            if mode == "kiss":
                                ours = os.path.join(tmp, f"{lidar}_kiss.tum")
                                kiss_process(os.path.join(sim, lidar), ours)
                                e = step_errors(truth, ours, offset, args.steps)
                                worst = max(x[0] for x in e), max(x[1] for x in e)
                                cells.append(f"{e[0][0]:5.2f} {e[0][1]:5.2f} / {worst[0]:5.2f} {worst[1]:5.2f}")
                                continue
                            ocfg = os.path.join(tmp, f"odo_{len(cells)}.toml")
                            first, *extra = mode.split("+")
                            value = f'"{first}"' if first not in ("true", "false") else first
                            open(ocfg, "w").write(f"startup_refine = {value}\n"
                                                  + "".join(f"{kv}\n" for kv in extra))
                            ours = os.path.join(tmp, f"{lidar}_{mode}.tum")
                            subprocess.run([BIN, "odometry", "--scans", os.path.join(sim, lidar),
                                            "--out", ours, "--quiet", "--config", ocfg],
                                           check=True, capture_output=True)
                            e = step_errors(truth, ours, offset, args.steps)
                            worst = max(x[0] for x in e), max(x[1] for x in e)
                            cells.append(f"{e[0][0]:5.2f} {e[0][1]:5.2f} / {worst[0]:5.2f} {worst[1]:5.2f}")
                        print(f"{model:7s} {profile:9s} {seed:3d} {lidar}  " + "  |  ".join(cells),
                              flush=True)


if __name__ == "__main__":
    main()

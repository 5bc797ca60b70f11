#!/usr/bin/env python3
"""Run `lidarcal demo` on seeds 1..N (default 10) and tabulate, per seed, the hand-eye error
against the truth with and without the motion covariances, both lidars' odometry drift and
their median motion standard deviations. Answers the simulator issue's question: is the
weighted estimate at least as accurate as the unweighted one, and are the partly occluded
lidar's motion covariances larger? Usage: bench/demo_seeds.py [N] (after cargo build --release).
"""
import re
import subprocess
import sys
import tempfile

BIN = "target/release/lidarcal"


def after(line, key):
    return float(re.search(re.escape(key) + r"\s*(-?[0-9.]+)", line).group(1))


def run(seed):
    with tempfile.TemporaryDirectory() as out:
        text = subprocess.run([BIN, "demo", "--seed", str(seed), "--out", out, "--quiet"],
                              check=True, capture_output=True, text=True).stdout
    line = lambda key: next(l for l in text.splitlines() if key in l)
    w, u = line("weighted by the covariances"), line("unweighted  ")
    med = line("median motion std:")
    return {
        "w_rot": after(w, "rotation"), "w_cm": after(w, "translation"),
        "u_rot": after(u, "rotation"), "u_cm": after(u, "translation"),
        "drift_a": after(line("  lidar_a "), "drift"), "drift_b": after(line("  lidar_b "), "drift"),
        "std_a": after(med, "lidar_a"), "std_b": after(med, "lidar_b"),
    }


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    print("seed  weighted deg / cm   unweighted deg / cm   drift a / b [%]   median std a / b [mm]")
    rows = []
    for seed in range(1, n + 1):
        r = run(seed)
        rows.append(r)
        print(f"{seed:4d}  {r['w_rot']:7.3f} / {r['w_cm']:5.2f}     {r['u_rot']:7.3f} / {r['u_cm']:5.2f}"
              f"       {r['drift_a']:4.2f} / {r['drift_b']:4.2f}       {r['std_a']:5.2f} / {r['std_b']:5.2f}",
              flush=True)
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


if __name__ == "__main__":
    main()

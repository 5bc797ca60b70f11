#!/usr/bin/env python3
"""Bag decoding side by side: lidarcal against the `rosbags` Python package on the same bags in
the same run, and lidarcal's peak memory on a 2 GB bag.

  bench/run_bag_bench.sh [--gb 2.0] [--repeat 5] [--keep DIR]

It writes (with rosbags) a ROS1 bag of HDL-64E-sized PointCloud2 scans (x y z intensity ring
time, 32-byte points, 130,000 points a scan, 10 Hz) of about 49 MB and one of --gb GB, then
times, alternating, `lidarcal info BAG --decode /points` (every message to a cloud of points
with intensity, ring and time, one thread) and rosbags reading the same messages and turning
each into an (n, 3) float32 xyz array with numpy (its fastest path: a structured view), both
from a warm page cache. Prints medians, the ratio, throughput, and lidarcal's peak resident
memory (/usr/bin/time) on the large bag.
"""
import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Reader as Reader1, Writer as Writer1
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS1_NOETIC)
PC2 = "sensor_msgs/msg/PointCloud2"
POINTS = 130_000
STEP = 32
BIN = os.environ.get("LIDARCAL_BIN", str(Path(__file__).resolve().parent.parent / "target/release/lidarcal"))


def write_bag(path, mbytes):
    per = POINTS * STEP
    n = max(1, int(mbytes * 1e6 / per))
    rng = np.random.default_rng(7)
    PF = TS.types["sensor_msgs/msg/PointField"]
    fields = [PF(name="x", offset=0, datatype=7, count=1), PF(name="y", offset=4, datatype=7, count=1),
              PF(name="z", offset=8, datatype=7, count=1), PF(name="intensity", offset=16, datatype=7, count=1),
              PF(name="ring", offset=20, datatype=4, count=1), PF(name="time", offset=24, datatype=7, count=1)]
    base = np.zeros(POINTS, dtype=np.dtype({"names": ["x", "y", "z", "intensity", "ring", "time"],
                                           "formats": ["<f4", "<f4", "<f4", "<f4", "<u2", "<f4"],
                                           "offsets": [0, 4, 8, 16, 20, 24], "itemsize": STEP}))
    for c in ("x", "y", "z"):
        base[c] = rng.normal(0, 30, POINTS)
    base["intensity"] = rng.uniform(0, 255, POINTS)
    base["ring"] = np.arange(POINTS) % 64
    base["time"] = np.linspace(0, 0.1, POINTS)
    data = np.frombuffer(base.tobytes(), np.uint8)
    with Writer1(path) as w:
        conn = w.add_connection("/points", PC2, typestore=TS)
        for k in range(n):
            t = 1_600_000_000_000_000_000 + k * 100_000_000
            hdr = TS.types["std_msgs/msg/Header"](seq=k, stamp=TS.types["builtin_interfaces/msg/Time"](
                sec=t // 10**9, nanosec=t % 10**9), frame_id="velodyne")
            msg = TS.types[PC2](header=hdr, height=1, width=POINTS, fields=fields, is_bigendian=False,
                                point_step=STEP, row_step=STEP * POINTS, data=data, is_dense=True)
            w.write(conn, t, TS.serialize_ros1(msg, PC2))
    return n


def rosbags_decode(path):
    """Seconds for rosbags to read every message and make its xyz array; points."""
    start = time.perf_counter()
    points = 0
    with Reader1(path) as r:
        for conn, _, raw in r.messages():
            msg = TS.deserialize_ros1(raw, conn.msgtype)
            off = {f.name: f.offset for f in msg.fields}
            dt = np.dtype({"names": ["x", "y", "z"], "formats": ["<f4"] * 3,
                           "offsets": [off["x"], off["y"], off["z"]], "itemsize": msg.point_step})
            a = np.frombuffer(msg.data, dtype=dt, count=msg.width * msg.height)
            xyz = np.stack([a["x"], a["y"], a["z"]], axis=1)
            points += len(xyz)
    return time.perf_counter() - start, points


def lidarcal_decode(path):
    start = time.perf_counter()
    out = subprocess.run([BIN, "info", str(path), "--decode", "/points"], capture_output=True,
                         text=True, env={**os.environ, "RAYON_NUM_THREADS": "1"})
    s = time.perf_counter() - start
    if out.returncode != 0:
        sys.exit(out.stderr)
    return s, out.stdout.strip()


def peak_rss_mb(args):
    out = subprocess.run(["/usr/bin/time", "-v", *args], capture_output=True, text=True)
    for line in out.stderr.splitlines():
        if "Maximum resident set size" in line:
            return int(line.split()[-1]) / 1024
    return float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--gb", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--keep")
    a = ap.parse_args()
    tmp = Path(a.keep) if a.keep else Path(tempfile.mkdtemp())
    tmp.mkdir(parents=True, exist_ok=True)
    small, big = tmp / "hdl64_49mb.bag", tmp / f"hdl64_{a.gb:g}gb.bag"
    for p, mb in ((small, 49), (big, a.gb * 1000)):
        if not p.exists():
            n = write_bag(p, mb)
            print(f"wrote {p} ({p.stat().st_size / 1e6:.0f} MB, {n} scans)")
    size = small.stat().st_size / 1e6
    rosbags_decode(small)
    lidarcal_decode(small)  # warm the page cache for both
    ours, theirs = [], []
    for _ in range(a.repeat):
        s, text = lidarcal_decode(small)
        ours.append(s)
        s, _ = rosbags_decode(small)
        theirs.append(s)
    mo, mt = statistics.median(ours), statistics.median(theirs)
    print(f"49 MB bag ({size:.1f} MB), {a.repeat} runs alternating, medians:")
    print(f"  lidarcal info --decode (whole process, 1 thread): {mo:.3f} s = {size / mo:.0f} MB/s   [{text}]")
    print(f"  rosbags + numpy xyz (read loop only):             {mt:.3f} s = {size / mt:.0f} MB/s")
    print(f"  ratio lidarcal / rosbags time: {mo / mt:.2f}")
    bsize = big.stat().st_size / 1e6
    start = time.perf_counter()
    rss = peak_rss_mb([BIN, "info", str(big), "--decode", "/points"])
    s = time.perf_counter() - start
    print(f"{bsize:.0f} MB bag: lidarcal info --decode peak RSS {rss:.0f} MB, {s:.1f} s ({bsize / s:.0f} MB/s, cold or warm cache as it comes)")
    rss2 = peak_rss_mb([BIN, "info", str(big)])
    print(f"{bsize:.0f} MB bag: lidarcal info peak RSS {rss2:.0f} MB")
    if not a.keep:
        for p in (small, big):
            p.unlink()


if __name__ == "__main__":
    main()

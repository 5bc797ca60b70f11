#!/usr/bin/env python3
"""Write bags with an independent implementation (the `rosbags` package) in every layout
lidarcal reads, with the points each message should decode to, for lidarcal's interop test
(crates/bag/tests/interop.rs) to read back bit for bit.

  bag_interop.py OUT_DIR [--real DATA_DIR]
  bag_interop.py --fuzz-seeds FUZZ_CORPUS_DIR     (small seeds for fuzz/: bag_file, bag_message)

OUT_DIR gets one recording per case and manifest.json: per case the recording, its topic, its
container, and per message the header stamp [ns] and the expected points as float64 rows
(x y z intensity time ring; NaN where the layout has no such field), in OUT_DIR/NAME.f64 (raw
little-endian). With --real, manifest.json also lists the topics and message counts rosbags
reports for the real bags in DATA_DIR/evo_testdata.
"""
import argparse
import json
import math
import struct
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

TS1 = get_typestore(Stores.ROS1_NOETIC)
TS2 = get_typestore(Stores.ROS2_HUMBLE)
LIVOX_MSG = """std_msgs/Header header
uint64 timebase
uint32 point_num
uint8 lidar_id
uint8[3] rsvd
CustomPoint[] points
"""
LIVOX_POINT = """uint32 offset_time
float32 x
float32 y
float32 z
uint8 reflectivity
uint8 tag
uint8 line
"""
for ts in (TS1, TS2):
    types = {}
    types.update(get_types_from_msg(LIVOX_POINT, "livox_ros_driver2/msg/CustomPoint"))
    types.update(get_types_from_msg(LIVOX_MSG, "livox_ros_driver2/msg/CustomMsg"))
    ts.register(types)

PC2 = "sensor_msgs/msg/PointCloud2"
LIVOX = "livox_ros_driver2/msg/CustomMsg"
F32, F64, U8, U16, U32 = 7, 8, 2, 4, 6
NP = {F32: "f4", F64: "f8", U8: "u1", U16: "u2", U32: "u4"}
SIZE = {F32: 4, F64: 8, U8: 1, U16: 2, U32: 4}

# Layouts: fields (name, offset, type), point_step, extra row bytes, height, big endian,
# time convention ('rel_s', 'rel_ns', 'abs_s'), NaN points.
LAYOUTS = {
    "velodyne": dict(fields=[("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("intensity", 16, F32),
                             ("ring", 20, U16), ("time", 24, F32)], step=32, row_pad=0, height=1,
                     big=False, time="rel_s", nan=3),
    "ouster": dict(fields=[("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("intensity", 16, F32),
                           ("t", 20, U32), ("reflectivity", 24, U16), ("ring", 26, U16)],
                   step=48, row_pad=0, height=8, big=False, time="rel_ns", nan=5),
    "hesai": dict(fields=[("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("intensity", 12, F32),
                          ("ring", 16, U16), ("timestamp", 24, F64)], step=32, row_pad=0,
                  height=1, big=False, time="abs_s", nan=0),
    "float64_bigendian_padded_rows": dict(
        fields=[("x", 0, F64), ("y", 8, F64), ("z", 16, F64), ("intensity", 24, U8)],
        step=32, row_pad=12, height=4, big=True, time=None, nan=2),
}

STAMP0_NS = 1_700_000_000_123_456_789
MESSAGES = 6
POINTS = 240


def seconds(ns):
    """lidarcal's stamp in seconds: exact division below 2^53 ns, else seconds + fraction."""
    if abs(ns) < 2**53:
        return ns / 1_000_000_000
    return float(ns // 1_000_000_000) + (ns % 1_000_000_000) / 1e9


def cloud_message(ts, layout, k, rng, ros1):
    L = LAYOUTS[layout]
    n = POINTS
    h = L["height"]
    w = n // h
    stamp = STAMP0_NS + k * 100_000_000
    endian = ">" if L["big"] else "<"
    row = w * L["step"] + L["row_pad"]
    data = bytearray(rng.integers(0, 255, size=h * row, dtype=np.uint8).tobytes())
    values = {}
    for name, off, typ in L["fields"]:
        if typ in (F32, F64):
            v = rng.normal(0, 20, size=n)
            if name in ("time", "timestamp"):
                v = np.sort(rng.uniform(0, 0.1, size=n))
                if L["time"] == "abs_s":
                    v = seconds(stamp) + v
        elif typ == U32:
            v = np.sort(rng.integers(0, 100_000_000, size=n))
        else:
            v = rng.integers(0, 2 ** (8 * SIZE[typ]) - 1, size=n)
        v = v.astype(endian + NP[typ])
        if name in ("x", "y", "z") and L["nan"]:
            v[rng.choice(n, L["nan"], replace=False)] = np.nan
        values[name] = v
        for i in range(n):
            r, c = divmod(i, w)
            at = r * row + c * L["step"] + off
            data[at:at + SIZE[typ]] = v[i:i + 1].tobytes()
    fields = [ts.types["sensor_msgs/msg/PointField"](name=name, offset=off, datatype=typ, count=1)
              for name, off, typ in L["fields"]]
    hdr = header(ts, stamp, ros1)
    msg = ts.types[PC2](header=hdr, height=h, width=w, fields=fields, is_bigendian=L["big"],
                        point_step=L["step"], row_step=row, data=np.frombuffer(bytes(data), np.uint8),
                        is_dense=L["nan"] == 0)
    # Expected rows: points with a non-finite coordinate dropped.
    x, y, z = (values[c].astype("f8") for c in "xyz")
    keep = np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
    inten = values.get("intensity")
    inten = inten.astype("f4").astype("f8") if inten is not None else np.full(n, np.nan)
    tname = next((f for f in ("time", "t", "timestamp") if f in values), None)
    if tname is None:
        t = np.full(n, np.nan)
    elif L["time"] == "rel_ns":
        t = values[tname].astype("f8") * 1e-9
    elif L["time"] == "abs_s":
        t = values[tname].astype("f8") - seconds(stamp)
    else:
        t = values[tname].astype("f8")
    ring = values["ring"].astype("f8") if "ring" in values else np.full(n, np.nan)
    rows = np.stack([x, y, z, inten, t, ring], axis=1)[keep]
    return stamp, msg, rows


def header(ts, stamp, ros1):
    t = ts.types["builtin_interfaces/msg/Time"](sec=stamp // 1_000_000_000,
                                                nanosec=stamp % 1_000_000_000)
    if ros1:
        return ts.types["std_msgs/msg/Header"](seq=0, stamp=t, frame_id="lidar")
    return ts.types["std_msgs/msg/Header"](stamp=t, frame_id="lidar")


def livox_message(ts, k, rng, ros1):
    n = POINTS
    stamp = STAMP0_NS + k * 100_000_000
    timebase = stamp - 5_000_000
    P = ts.types["livox_ros_driver2/msg/CustomPoint"]
    offs = np.sort(rng.integers(0, 100_000_000, size=n)).astype("u4")
    xyz = rng.normal(0, 20, size=(n, 3)).astype("f4")
    xyz[7, 1] = np.nan
    refl = rng.integers(0, 255, size=n).astype("u1")
    line = rng.integers(0, 6, size=n).astype("u1")
    pts = [P(offset_time=int(offs[i]), x=float(xyz[i, 0]), y=float(xyz[i, 1]), z=float(xyz[i, 2]),
             reflectivity=int(refl[i]), tag=0, line=int(line[i])) for i in range(n)]
    msg = ts.types[LIVOX](header=header(ts, stamp, ros1), timebase=timebase, point_num=n, lidar_id=0,
                          rsvd=np.zeros(3, np.uint8), points=pts)
    base = seconds(timebase - stamp)
    t = base + offs.astype("f8") * 1e-9
    rows = np.stack([xyz[:, 0].astype("f8"), xyz[:, 1].astype("f8"), xyz[:, 2].astype("f8"),
                     refl.astype("f8"), t, line.astype("f8")], axis=1)
    keep = np.isfinite(rows[:, :3]).all(axis=1)
    return stamp, msg, rows[keep]


def write_case(out, name, container, layout, compression=None):
    rng = np.random.default_rng(sum(map(ord, name)) * 7919)
    ros1 = container == "ros1"
    ts = TS1 if ros1 else TS2
    msgtype = LIVOX if layout == "livox" else PC2
    messages = []
    for k in range(MESSAGES):
        if layout == "livox":
            messages.append(livox_message(ts, k, rng, ros1))
        else:
            messages.append(cloud_message(ts, layout, k, rng, ros1))
    topic = "/points"
    if ros1:
        path = out / f"{name}.bag"
        w = Writer1(path)
        if compression:
            w.set_compression(getattr(Writer1.CompressionFormat, compression))
        with w:
            conn = w.add_connection(topic, msgtype, typestore=ts)
            for stamp, msg, _ in messages:
                w.write(conn, stamp, ts.serialize_ros1(msg, msgtype))
    else:
        path = out / name
        plugin = StoragePlugin.MCAP if container == "mcap" else StoragePlugin.SQLITE3
        with Writer2(path, version=8, storage_plugin=plugin) as w:
            conn = w.add_connection(topic, msgtype, typestore=ts)
            for stamp, msg, _ in messages:
                w.write(conn, stamp, ts.serialize_cdr(msg, msgtype))
    rows = np.concatenate([r for _, _, r in messages]).astype("<f8")
    (out / f"{name}.f64").write_bytes(rows.tobytes())
    return {"name": name, "recording": str(path), "topic": topic, "container": container,
            "layout": layout, "stamps_ns": [s for s, _, _ in messages],
            "points": [len(r) for _, _, r in messages], "expected": str(out / f"{name}.f64")}


def real_counts(data):
    from rosbags.highlevel import AnyReader
    out = []
    d = Path(data) / "evo_testdata"
    for name in ("ROS_example.bag", "tf_example.bag", "tf_example", "nav2_turtlebot.mcap"):
        p = d / name
        if not p.exists():
            continue
        with AnyReader([p], default_typestore=TS2) as r:
            counts = {}
            for c in r.connections:
                counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
            out.append({"recording": str(p), "topics": counts})
    return out


def fuzz_seeds(corpus):
    """Tiny recordings and messages (2 messages of 8 points) as fuzzing seeds."""
    global MESSAGES, POINTS
    MESSAGES, POINTS = 2, 8
    import tempfile
    files, msgs = Path(corpus) / "bag_file", Path(corpus) / "bag_message"
    files.mkdir(parents=True, exist_ok=True)
    msgs.mkdir(parents=True, exist_ok=True)
    magic = {"ros1": (0, b"#ROSBAG V2.0\n"), "mcap": (1, b"\x89MCAP0\r\n"), "db3": (2, b"SQLite format 3\0")}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for container in ("ros1", "mcap", "db3"):
            for layout in ("velodyne", "livox"):
                case = write_case(tmp, f"{container}_{layout}", container, layout)
                rec = Path(case["recording"])
                if rec.is_dir():
                    rec = next(p for p in rec.iterdir() if p.suffix in (".db3", ".mcap"))
                pick, m = magic[container]
                data = rec.read_bytes()
                assert data.startswith(m)
                (files / f"{container}_{layout}").write_bytes(bytes([pick]) + data[len(m):])
        rng = np.random.default_rng(1)
        for layout in LAYOUTS:
            for ros1, ts in ((True, TS1), (False, TS2)):
                _, msg, _ = cloud_message(ts, layout, 0, rng, ros1)
                raw = ts.serialize_ros1(msg, PC2) if ros1 else ts.serialize_cdr(msg, PC2)
                (msgs / f"{layout}_{'ros1' if ros1 else 'cdr'}").write_bytes(bytes(raw))
    print(f"seeds written to {files} and {msgs}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out", nargs="?")
    ap.add_argument("--real")
    ap.add_argument("--fuzz-seeds")
    a = ap.parse_args()
    if a.fuzz_seeds:
        fuzz_seeds(a.fuzz_seeds)
        return
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = []
    for layout in LAYOUTS:
        cases.append(write_case(out, f"ros1_{layout}", "ros1", layout))
        cases.append(write_case(out, f"db3_{layout}", "db3", layout))
        cases.append(write_case(out, f"mcap_{layout}", "mcap", layout))
    for comp in ("BZ2", "LZ4"):
        cases.append(write_case(out, f"ros1_velodyne_{comp.lower()}", "ros1", "velodyne", comp))
    for container in ("ros1", "db3", "mcap"):
        cases.append(write_case(out, f"{container}_livox", container, "livox"))
    manifest = {"cases": cases, "real": real_counts(a.real) if a.real else []}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    print(f"{len(cases)} recordings written to {out}")


if __name__ == "__main__":
    main()

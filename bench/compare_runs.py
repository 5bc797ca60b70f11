#!/usr/bin/env python3
"""Compare two builds run by run: two folders of `LIDARCAL_TRAP_DUMP` outputs (one
`FAMILY-SEED-INTERVAL.json` per run, `.err` for a refusal). A run agrees when both builds
refused with the same first line, or both gave results whose every number agrees within
--tol (relative, at least absolute 1e-12) and every other value is equal; warnings are compared
as text (temporary folders' names aside). Prints each disagreement and a count; exits 1 when any run disagrees.

  bench/compare_runs.py OLD_DIR NEW_DIR [--tol 1e-9] [--ignore KEY,...]
"""
import argparse
import json
import os
import re
import sys

# A temporary folder's name (tempfile's `.tmpXXXXXX`) differs from run to run.
TEMP = re.compile(r"[^\s'\"]*/\.tmp[A-Za-z0-9]+")


def same_text(a, b):
    return TEMP.sub("TMP", a) == TEMP.sub("TMP", b)


def diff(a, b, path, tol, ignore, out):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in ignore:
                continue
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'new' if k in b else 'old'}")
                continue
            diff(a[k], b[k], f"{path}/{k}", tol, ignore, out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} against {len(b)} items")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{i}]", tol, ignore, out)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if abs(a - b) > max(1e-12, tol * max(abs(a), abs(b))):
            out.append(f"{path}: {a} against {b}")
    elif isinstance(a, str) and isinstance(b, str) and same_text(a, b):
        return
    elif a != b:
        out.append(f"{path}: {str(a)[:100]!r} against {str(b)[:100]!r}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("--ignore", default="")
    args = ap.parse_args()
    ignore = set(k for k in args.ignore.split(",") if k)
    names = sorted(set(os.listdir(args.old)) | set(os.listdir(args.new)))
    stems = sorted(set(n.rsplit(".", 1)[0] for n in names))
    bad = 0
    for stem in stems:
        found = []
        for d in (args.old, args.new):
            for ext in ("json", "err"):
                p = os.path.join(d, f"{stem}.{ext}")
                if os.path.exists(p):
                    found.append((ext, open(p).read()))
                    break
            else:
                found.append((None, None))
        (ea, ta), (eb, tb) = found
        out = []
        if ea != eb:
            out.append(f"old {ea}, new {eb}")
        elif ea == "err":
            first = lambda t: next((l for l in t.splitlines() if l.strip()), "")
            if not same_text(first(ta), first(tb)):
                out.append(f"refusals differ: {first(ta)[:100]!r} / {first(tb)[:100]!r}")
        elif ea == "json":
            diff(json.loads(ta), json.loads(tb), "", args.tol, ignore, out)
        if out:
            bad += 1
            print(f"{stem}:")
            for line in out[:8]:
                print(f"    {line}")
    print(f"{len(stems) - bad} of {len(stems)} runs agree")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()

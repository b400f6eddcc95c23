#!/usr/bin/env python3
"""Compare two `bench/unchanged.sh run` output folders: byte-identical files, and the time-bearing ones
(bench.csv, bench_stages.csv, report.json, bench.json) with their time fields removed.
usage: python3 bench/unchanged_diff.py BEFORE AFTER"""
import csv, io, json, os, re, sys

ref, aft = sys.argv[1], sys.argv[2]
SKIP = {".seamflow.lock"}
SKIP_EXT = (".log", ".html", ".md")
TIMEKEY = re.compile(r"(time|wall|cpu|elapsed|_s$|^s$|secs|started|finished|pid|date|host|out_dir|output|^out$|path|dir)", re.I)

def strip(v):
    if isinstance(v, dict):
        if isinstance(v.get("key"), str) and TIMEKEY.search(v["key"]):
            return None
        return {k: strip(x) for k, x in v.items() if not TIMEKEY.search(k)}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v

def csv_wo_time(p):
    with open(p, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return rows
    keep = [i for i, h in enumerate(rows[0]) if not TIMEKEY.search(h)]
    return [[r[i] for i in keep if i < len(r)] for r in rows]

same = diff = loose_same = 0
bad, missing = [], []
for root, _, files in os.walk(ref):
    for fn in sorted(files):
        if fn in SKIP or fn.endswith(SKIP_EXT):
            continue
        a = os.path.join(root, fn)
        rel = os.path.relpath(a, ref)
        b = os.path.join(aft, rel)
        if not os.path.exists(b):
            missing.append(rel)
            continue
        with open(a, "rb") as fa, open(b, "rb") as fb:
            if fa.read() == fb.read():
                same += 1
                continue
        ok = False
        if fn in ("bench.csv", "bench_stages.csv"):
            ok = csv_wo_time(a) == csv_wo_time(b)
        elif fn.endswith(".json") and fn != "trajectory.json":
            try:
                ta = open(a).read().replace(os.path.abspath(ref), "<OUT>")
                tb = open(b).read().replace(os.path.abspath(aft), "<OUT>")
                ok = strip(json.loads(ta)) == strip(json.loads(tb))
            except Exception:
                ok = False
        elif fn.endswith(".ron"):
            def lines(p, root):
                t = open(p).read().replace(os.path.abspath(root), "<OUT>")
                return [l for l in t.splitlines() if not re.search(r"(_s|time|wall|cpu|pid|host|started|finished)\s*:", l)]
            ok = lines(a, ref) == lines(b, aft)
        if ok:
            loose_same += 1
        else:
            diff += 1
            bad.append(rel)
extra = []
for root, _, files in os.walk(aft):
    for fn in files:
        rel = os.path.relpath(os.path.join(root, fn), aft)
        if fn in SKIP or fn.endswith(SKIP_EXT):
            continue
        if not os.path.exists(os.path.join(ref, rel)):
            extra.append(rel)
print(f"byte-identical: {same}; identical without time fields: {loose_same}; DIFFERENT: {diff}; missing in after: {len(missing)}; only in after: {len(extra)}")
for r in bad[:60]:
    print("  differs:", r)
for r in missing[:30]:
    print("  missing:", r)
for r in extra[:30]:
    print("  only in after:", r)
# exit codes of the runs
ea, eb = os.path.join(ref, "exits.txt"), os.path.join(aft, "exits.txt")
if os.path.exists(ea) and os.path.exists(eb):
    la, lb = open(ea).read().splitlines(), open(eb).read().splitlines()
    for x, y in zip(la, lb):
        if x != y:
            print("  exit differs:", x, "->", y)
sys.exit(1 if diff or missing else 0)

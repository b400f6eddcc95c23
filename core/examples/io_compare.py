#!/usr/bin/env python3
"""Open3D's and PCL's load times on the files io_compare.rs leaves behind.

    mkdir -p /tmp/io && IO_COMPARE_KEEP=/tmp/io cargo run -p seamflow-core --release \
        --features compare-crates --example io_compare
    python3 core/examples/io_compare.py /tmp/io

Open3D: median of 5 `o3d.io.read_point_cloud` calls. PCL: the load time that
`pcl_pcd2ply` / `pcl_ply2pcd` print (pcl-tools), median of 5.
"""

import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import open3d as o3d

d = Path(sys.argv[1] if len(sys.argv) > 1 else "/tmp/io")
print(f"{'file / reader':<34} {'ms':>10}")
for name in ["cloud.ply", "cloud.pcd", "compressed.pcd", "ascii.pcd", "ascii.ply"]:
    p = d / name
    ts = []
    for _ in range(5):
        s = time.perf_counter()
        pc = o3d.io.read_point_cloud(str(p))
        ts.append(time.perf_counter() - s)
    print(f"{name + ' Open3D':<34} {statistics.median(ts) * 1e3:>10.1f}   ({len(pc.points)} points)")
    tool, out = ("pcl_ply2pcd", "/tmp/_pcl_out.pcd") if name.endswith(".ply") else ("pcl_pcd2ply", "/tmp/_pcl_out.ply")
    ts = []
    for _ in range(5):
        r = subprocess.run([tool, str(p), out], capture_output=True, text=True)
        m = re.search(r"Loading .*?\[done, ([0-9.]+) ms", r.stdout + r.stderr)
        if m:
            ts.append(float(m.group(1)))
    if ts:
        print(f"{name + ' PCL (' + tool + ')':<34} {statistics.median(ts):>10.1f}")

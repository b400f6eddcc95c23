"""Side-by-side timing of seamflow, Open3D and PCL's command-line tools (see run_peers.sh).

    python3 bench/bench.py --bin target/release/seamflow --data DIR --out results.json
                           [--runs 3] [--only CASE ...] [--skip CASE ...]

DIR holds the inputs run_peers.sh prepares: {raw100k,raw1m,table1m,vox1m}.{ply,pcd} (xyz
float32) and meta_<stem>.json, the synth descriptions that give the normals' truth. Every run is a whole process under
`/usr/bin/time -v`: wall time (measured here around the process), user + system CPU time and
peak RSS. For each case the tools take turns run after run (seamflow, Open3D, PCL, seamflow,
...), so slow drifts in the machine's load hit all of them alike; the load average is
recorded before and after each case. The medians of the runs are reported.
"""

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import cloudio  # noqa: E402
import normals_accuracy  # noqa: E402


def cases(data, sf, py):
    """(name, input, meta for normals or None, {tool: (argv, output path)})."""
    o3d = [py, os.path.join(HERE, "o3d_stage.py")]
    out = os.path.join(data, "out")

    def io(stem):
        return os.path.join(data, stem + ".ply"), os.path.join(data, stem + ".pcd")

    def o(case, tool, ext):
        return os.path.join(out, f"{case}.{tool}.{ext}")

    def apply(case, src, stage, *params):
        dst = o(case, "seamflow", "ply")
        return [sf, "apply", stage, *params, "--input", src, "--output", dst], dst

    def open3d(case, src, stage, *params):
        dst = o(case, "open3d", "ply")
        return [*o3d, stage, src, dst, *params], dst

    def pcl(case, tool, src, *args):
        dst = o(case, "pcl", "pcd")
        return [tool, src, dst, *args], dst

    out_cases = []
    ply, pcd = io("raw1m")
    c = "voxel_1m"
    out_cases.append((c, "raw1m", None, {
        "seamflow": apply(c, ply, "VoxelGrid", "leaf=1.0"),
        "open3d": open3d(c, ply, "voxel", "leaf=1.0"),
        "pcl": pcl(c, "pcl_voxel_grid", pcd, "-leaf", "1,1,1"),
    }))
    for stem in ["raw100k", "vox1m", "raw1m"]:
        ply, pcd = io(stem)
        c = f"normals_{stem}"
        out_cases.append((c, stem, os.path.join(data, f"meta_{stem}.json"), {
            # Unoriented, as Open3D and PCL's tool leave them (the accuracy is sign-agnostic).
            "seamflow": apply(c, ply, "PcaNormals", "radius=3.0", "orient=none"),
            "open3d": open3d(c, ply, "normals", "radius=3.0"),
            "pcl": pcl(c, "pcl_normal_estimation", pcd, "-radius", "3"),
        }))
    for stem in ["raw100k", "raw1m"]:
        ply, pcd = io(stem)
        c = f"sor_{stem.replace('raw', '')}"
        out_cases.append((c, stem, None, {
            "seamflow": apply(c, ply, "StatisticalOutlierRemoval", "mean_k=20", "std_ratio=2.0"),
            # Open3D counts the point itself among its neighbours: 21 = PCL's 20 + itself.
            "open3d": open3d(c, ply, "sor", "nb_neighbors=21", "std_ratio=2.0"),
            "pcl": pcl(c, "pcl_outlier_removal", pcd, "-method", "statistical",
                       "-mean_k", "20", "-std_dev_mul", "2"),
        }))
    ply, pcd = io("table1m")
    c = "ransac_1m"
    out_cases.append((c, "table1m", None, {
        # PCL's tool writes the plane's inliers; all three do the same here.
        "seamflow": apply(c, ply, "RansacPlane", "distance=0.5", "max_iterations=1000",
                          "probability=0.99", "mode=keep"),
        "open3d": open3d(c, ply, "ransac", "distance=0.5", "iterations=1000",
                         "probability=0.99"),
        "pcl": pcl(c, "pcl_sac_segmentation_plane", pcd, "-thresh", "0.5", "-max_it", "1000"),
    }))
    ply, pcd = io("raw1m")
    c = "mls_1m"
    # Open3D has no moving least squares. PCL's tool fits without computing normals.
    out_cases.append((c, "raw1m", None, {
        "seamflow": apply(c, ply, "MlsSmooth", "radius=3.0", "order=2", "sqr_gauss_param=9.0",
                          "compute_normals=false"),
        "pcl": pcl(c, "pcl_mls_smoothing", pcd, "-radius", "3", "-sqr_gauss_param", "9",
                   "-polynomial_order", "2"),
    }))
    return out_cases


def loadavg():
    with open("/proc/loadavg") as f:
        return [float(x) for x in f.read().split()[:3]]


_TIME_RE = {
    "rss_kib": re.compile(r"Maximum resident set size \(kbytes\): (\d+)"),
    "user_s": re.compile(r"User time \(seconds\): ([\d.]+)"),
    "sys_s": re.compile(r"System time \(seconds\): ([\d.]+)"),
}
_INNER = {
    "seamflow": re.compile(r"points in ([\d.]+) s \(read ([\d.]+) s, write ([\d.]+) s"),
    "open3d": re.compile(r"open3d \w+: \d+ -> \d+ points in ([\d.]+) s"),
    # Loading [done, X ms], Computing [done, X ms], Saving [done, X ms], all on stdout.
    "pcl": re.compile(r"\[done, ([\d.]+) ms"),
}


def run_once(tool, argv, timeout):
    cmd = ["/usr/bin/time", "-v", *argv]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    text = p.stdout + p.stderr
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed ({p.returncode}):\n{text[-3000:]}")
    r = {"wall_s": wall}
    for k, rx in _TIME_RE.items():
        m = rx.search(p.stderr)
        r[k] = float(m.group(1)) if m else None
    m = _INNER[tool].search(text)
    if tool == "pcl":
        done = _INNER["pcl"].findall(p.stdout)
        m = None
        if len(done) >= 2:
            r["stage_s"] = float(done[1]) / 1000.0
    if m:
        if tool == "seamflow":
            r["stage_s"], r["read_s"], r["write_s"] = map(float, m.groups())
        else:
            r["stage_s"] = float(m.group(1))
    return r


def median(rows, key):
    v = [r[key] for r in rows if r.get(key) is not None]
    return statistics.median(v) if v else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--skip", nargs="*", default=[])
    ap.add_argument("--tools", nargs="*", help="only these tools (seamflow, open3d, pcl)")
    ap.add_argument("--timeout", type=float, default=1800)
    a = ap.parse_args()
    os.makedirs(os.path.join(a.data, "out"), exist_ok=True)
    results = {}
    if os.path.exists(a.out):
        with open(a.out) as f:
            results = json.load(f)
    results.setdefault("cases", {})
    for name, stem, meta, tools in cases(a.data, a.bin, sys.executable):
        if (a.only and name not in a.only) or name in a.skip:
            continue
        if a.tools:
            tools = {t: v for t, v in tools.items() if t in a.tools}
        entry = {"input": stem, "input_points": cloudio.header_count(
            os.path.join(a.data, stem + ".ply")), "load_before": loadavg(),
            "started": time.strftime("%H:%M:%S"), "tools": {}}
        runs = {t: [] for t in tools}
        for i in range(a.runs):
            for tool, (argv, _) in tools.items():
                r = run_once(tool, argv, a.timeout)
                runs[tool].append(r)
                print(f"{name:18} {tool:9} run {i + 1}: {r['wall_s']:7.3f} s wall, "
                      f"{(r['rss_kib'] or 0) / 1024:7.1f} MiB", flush=True)
        entry["load_after"] = loadavg()
        for tool, (argv, dst) in tools.items():
            rows = runs[tool]
            t = {
                "command": " ".join(argv),
                "runs": rows,
                "wall_s": median(rows, "wall_s"),
                "cpu_s": statistics.median(
                    [r["user_s"] + r["sys_s"] for r in rows if r["user_s"] is not None]),
                "rss_mib": median(rows, "rss_kib") / 1024.0,
                "stage_s": median(rows, "stage_s"),
                "read_s": median(rows, "read_s"),
                "output_points": cloudio.header_count(dst),
            }
            if meta:
                t["accuracy"] = normals_accuracy.evaluate(json.load(open(meta)), dst, 3.0)
            entry["tools"][tool] = t
        results["cases"][name] = entry
        with open(a.out, "w") as f:
            json.dump(results, f, indent=1)
    print(f"results in {a.out}")


if __name__ == "__main__":
    main()

"""The BENCHMARKS.md table from bench.py's results.json.

    python3 bench/table.py results.json

Per case: whole-process wall time (median), peak RSS, the ratio of the faster peer's time to
seamflow's (≥ 2 passes the issue's target), load average before/after, and for normals the
mean angular error against the analytic cylinder normals (sign-agnostic, degrees).
"""

import json
import sys


def fmt(v, spec):
    return "—" if v is None else format(v, spec)


def main(path):
    r = json.load(open(path))["cases"]
    print("| case | input pts | seamflow s | Open3D s | PCL s | ratio | 2× | seamflow MiB | "
          "Open3D MiB | PCL MiB | load |")
    print("|---|---:|---:|---:|---:|---:|:-:|---:|---:|---:|---|")
    acc = []
    for name, e in r.items():
        t = e["tools"]
        w = {k: t[k]["wall_s"] if k in t else None for k in ("seamflow", "open3d", "pcl")}
        m = {k: t[k]["rss_mib"] if k in t else None for k in ("seamflow", "open3d", "pcl")}
        peers = [v for k, v in w.items() if k != "seamflow" and v is not None]
        ratio = min(peers) / w["seamflow"] if peers and w["seamflow"] else None
        ok = "—" if ratio is None else ("pass" if ratio >= 2.0 else "miss")
        load = f"{e['load_before'][0]:.1f}→{e['load_after'][0]:.1f}"
        print(f"| {name} | {e['input_points']:,} | {fmt(w['seamflow'], '.3f')} | "
              f"{fmt(w['open3d'], '.3f')} | {fmt(w['pcl'], '.3f')} | {fmt(ratio, '.1f')} | {ok} | "
              f"{fmt(m['seamflow'], '.0f')} | {fmt(m['open3d'], '.0f')} | {fmt(m['pcl'], '.0f')} | "
              f"{load} |")
        for k in ("seamflow", "open3d", "pcl"):
            a = t.get(k, {}).get("accuracy")
            if a:
                acc.append((name, k, a))
    print()
    print("CPU time (user + system, all threads; median), the fairer figure when the machine is "
          "shared:")
    print()
    print("| case | seamflow CPU s | Open3D CPU s | PCL CPU s | CPU ratio |")
    print("|---|---:|---:|---:|---:|")
    for name, e in r.items():
        t = e["tools"]
        c = {k: t[k]["cpu_s"] if k in t else None for k in ("seamflow", "open3d", "pcl")}
        peers = [v for k, v in c.items() if k != "seamflow" and v is not None]
        ratio = min(peers) / c["seamflow"] if peers and c["seamflow"] else None
        print(f"| {name} | {fmt(c['seamflow'], '.2f')} | {fmt(c['open3d'], '.2f')} | "
              f"{fmt(c['pcl'], '.2f')} | {fmt(ratio, '.1f')} |")
    if acc:
        print()
        print("| case | tool | mean ° | median ° | interior mean ° | non-finite |")
        print("|---|---|---:|---:|---:|---:|")
        for name, k, a in acc:
            print(f"| {name} | {k} | {a['mean_deg']:.3f} | {a['median_deg']:.3f} | "
                  f"{a['interior_mean_deg']:.3f} | {a['non_finite_normals']} |")


if __name__ == "__main__":
    main(sys.argv[1])

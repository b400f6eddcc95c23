#!/usr/bin/env python3
"""Real-like single views of the DN100 x DN50 tee through graphs/saddle.ron: how many wrong fits
SeamRefine's support guards refuse and how many right fits still pass (issue 11 item 4).

Each case is `bench/synth/real_like_pipe_on_plate.json` as a saddle (one structured-light view
with a projector, no clamps, mm) with, drawn per seed: range noise sigma 0.5-1 mm, pixel spacing
2-3 mm, camera distance 350-700 mm, elevation 20-85 deg, azimuth 0-360 deg, a table or none.
saddle.ron runs twice: as it is (`guarded`) and with the guards off (`--set
refine.max_off_model=1 --set refine.min_supported=0`: the model asked for explicitly). A fit is
*right* when both fitted radii are within 5 % of the truth's (57.15 / 30 mm).

    python3 bench/single_views.py --out /tmp/sv [--cases 80] [--seed 3000] [--seamflow PATH]

Writes OUT/cases.csv (one row per case) and prints the counts.
"""

import argparse
import collections
import csv
import json
import os
import random
import subprocess

OFF = ["--set", "refine.max_off_model=1", "--set", "refine.min_supported=0"]
TRUE_R = (57.15, 30.0)


def metric(node, key):
    try:
        return node["metrics"]["values"][key]["value"]
    except (KeyError, TypeError):
        return None


def run(seamflow, case, tag, extra):
    out = os.path.join(case, tag)
    p = subprocess.run([seamflow, "-q", "run", "graphs/saddle.ron", "--input",
                        os.path.join(case, "scan.pcd"), "--out", out] + extra,
                       capture_output=True, text=True)
    with open(os.path.join(out, "report.json")) as f:
        rep = json.load(f)
    nodes = {n["id"]: n for n in rep.get("nodes", [])}
    mean = None
    if p.returncode == 0:
        e = subprocess.run([seamflow, "-q", "eval", "--truth", os.path.join(case, "truth.csv"),
                            "--seam", os.path.join(out, "seam.csv"), "--json"],
                           capture_output=True, text=True, check=True)
        mean = json.loads(e.stdout)["mean_3d_mm"]
    return p.returncode, rep.get("failed_node") or "", nodes, mean


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--cases", type=int, default=80)
    ap.add_argument("--seed", type=int, default=3000)
    ap.add_argument("--seamflow", default="target/release/seamflow")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    cfg = "bench/synth/real_like_pipe_on_plate.json"
    rows = []
    for i in range(a.cases):
        seed = a.seed + i
        rnd = random.Random(seed)
        view = dict(noise_sigma=round(rnd.uniform(0.5, 1.0), 2),
                    point_spacing=round(rnd.uniform(2.0, 3.0), 2),
                    view_distance=round(rnd.uniform(350, 700)),
                    view_elevation_deg=round(rnd.uniform(20, 85)),
                    view_azimuth_deg=round(rnd.uniform(0, 360)),
                    table=rnd.choice(["true", "false"]))
        case = os.path.join(a.out, f"c{i:03d}")
        sets = ["joint=saddle", "clamps=0", 'units="mm"'] + [f"{k}={v}" for k, v in view.items()]
        cmd = [a.seamflow, "-q", "synth", "--out", case, "--config", cfg, "--seed", str(seed)]
        for s in sets:
            cmd += ["--set", s]
        subprocess.run(cmd, check=True, capture_output=True)
        row = dict(case=f"c{i:03d}", seed=seed, **view)
        g_rc, g_node, _, g_mean = run(a.seamflow, case, "guarded", [])
        # the station counts from the unguarded run, whose SeamRefine always completes
        m_rc, m_node, nodes, m_mean = run(a.seamflow, case, "model", OFF)
        pipes, refine = nodes.get("pipes"), nodes.get("refine")
        radii = (metric(pipes, "main_radius"), metric(pipes, "branch_radius"))
        fit = "none"
        if refine is not None and None not in radii:
            ok = all(abs(r - t) <= 0.05 * t for r, t in zip(radii, TRUE_R))
            fit = "right" if ok else "wrong"
        row.update(fit=fit, main_r=radii[0], branch_r=radii[1],
                   guarded_rc=g_rc, guarded_failed=g_node, guarded_mean_mm=g_mean,
                   model_rc=m_rc, model_failed=m_node, model_mean_mm=m_mean)
        for k in ["total", "refined", "thin", "no_data", "one_side", "off_model"]:
            row[k] = metric(refine, "stations_" + k)
        rows.append(row)
    with open(os.path.join(a.out, "cases.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    before = collections.Counter(r["guarded_failed"] for r in rows if r["fit"] == "none")
    print(f"{len(rows)} single views; failed before SeamRefine (same with the guards off): "
          f"{sum(before.values())} {dict(before)}")
    for fit in ["right", "wrong"]:
        rs = [r for r in rows if r["fit"] == fit]
        g = sum(r["guarded_rc"] == 0 for r in rs)
        m = sum(r["model_rc"] == 0 for r in rs)
        means = [r["guarded_mean_mm"] for r in rs if r["guarded_mean_mm"] is not None]
        mm = [r["model_mean_mm"] for r in rs if r["model_mean_mm"] is not None]
        print(f"{fit} fits: {len(rs)}; exit 0 guarded {g}, guards off {m}; "
              f"refused by the guards {sum(r['guarded_failed'] == 'refine' for r in rs)}; "
              f"mean 3-D error guarded {fmt(means)}, guards off {fmt(mm)} mm")
        sup = [(r["refined"] + r["thin"]) / r["total"] for r in rs if r["total"]]
        if sup:
            print(f"  supported share (refined + thin) {min(sup):.3f}-{max(sup):.3f}")


def fmt(v):
    return f"{min(v):.3f}-{max(v):.3f}" if v else "-"


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Write a held-out set of random synthetic saddle scans, unlike the built-in suite.

The built-in suite (`seamflow synth --cases 18`) is what the graphs were developed on; this set
draws every geometry and sensor parameter at random (seeded), so the accuracy measured on it
is that of scans nobody tuned for: main radius 21–162 mm, r/R 0.3–0.95, axis angle 45–90°,
eccentric branches, range noise σ 0.02–0.2 mm, 2–6 views, point spacing 0.4–1.0 mm,
200k–600k points, sometimes tack welds, a 0.8 mm gap or 1 % ovality.

    python3 bench/holdout.py --out /tmp/holdout [--cases 14] [--seed 2026] [--seamflow PATH]
    seamflow bench graphs/saddle.ron graphs/saddle_beta.ron --cases /tmp/holdout --out OUT

Each case's folder also keeps its config as config.json (`seamflow synth --config` input).
"""

import argparse
import json
import os
import random
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--cases", type=int, default=14)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--seamflow", default="target/release/seamflow")
    a = ap.parse_args()

    os.makedirs(a.out, exist_ok=True)
    # the defaults of the suite's first case, as `seamflow synth` writes them
    probe = os.path.join(a.out, ".probe")
    subprocess.run([a.seamflow, "-q", "synth", "--out", probe, "--cases", "1"], check=True)
    with open(os.path.join(probe, "suite.json")) as f:
        base = json.load(f)[0]["config"]

    rnd = random.Random(a.seed)
    for i in range(a.cases):
        c = dict(base)
        big_r = rnd.choice([21.3, 30.15, 44.45, 57.15, 84.15, 109.55, 162.0])
        k = rnd.uniform(0.3, 0.95)
        c.update(
            main_radius=big_r,
            branch_radius=round(big_r * k, 2),
            axis_angle_deg=round(rnd.uniform(45, 90), 1),
            axis_offset=round(rnd.choice([0, 0, rnd.uniform(-0.4, 0.4) * (big_r - big_r * k)]), 2),
            noise_sigma=round(rnd.uniform(0.02, 0.2), 3),
            views=rnd.choice([2, 3, 4, 5, 6]),
            point_spacing=round(rnd.uniform(0.4, 1.0), 2),
            main_length=max(6 * big_r, 120),
            branch_length=2.5 * big_r + 60,
            target_points=rnd.choice([200000, 400000, 600000]),
            tacks=rnd.choice([0, 0, 3]),
            gap=rnd.choice([0, 0, 0.8]),
            ovality=rnd.choice([0, 0, 0.01]),
            seed=rnd.randrange(1 << 60),
        )
        c["branch_wall"] = min(base["branch_wall"], 0.15 * c["branch_radius"])
        name = (
            f"h{i:02d}_R{big_r:g}_k{k:.2f}_a{c['axis_angle_deg']:g}"
            f"_s{c['noise_sigma']}_v{c['views']}"
        )
        path = os.path.join(a.out, name + ".json")
        with open(path, "w") as f:
            json.dump(c, f, indent=1)
        r = subprocess.run(
            [a.seamflow, "-q", "synth", "--config", path, "--out", os.path.join(a.out, name)],
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            sys.exit(f"{name}: {r.stderr.strip()}")
        os.replace(path, os.path.join(a.out, name, "config.json"))
        print(name)
    subprocess.run(["rm", "-rf", probe], check=True)


if __name__ == "__main__":
    main()

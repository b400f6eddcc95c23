"""Accuracy of estimated normals against the analytic surface normals of a synthetic tee.

    python3 bench/normals_accuracy.py META.json CLOUD.{ply,pcd} [--radius R] [--json]

META.json is the `seamflow synth` case description: main pipe (axis point, direction,
radius, axial range), branch pipe (axis, radius, length) and table plane, all in the scan's
frame. For every point of CLOUD (any tool's output, any order, raw or voxelised) the truth is
the normal of the nearest of those analytic surfaces: radial from the axis on a pipe, the
plane normal on the table. The error is sign-agnostic: acos |n · n_true|, in degrees.

Reported: the mean and median over all surface points (points farther than 1 mm from every
surface — the synthetic outliers — are left out), and the mean over "interior" points whose
second-nearest surface is more than R (the normal radius) away, where the neighbourhood lies
on one smooth surface and the truth is unambiguous. Non-finite normals (PCL writes NaN where a
point has fewer than 3 neighbours) are counted, not averaged.
"""

import json
import sys

import numpy as np

import cloudio


def _radial(p, point, axis):
    a = np.asarray(point)
    d = np.asarray(axis) / np.linalg.norm(axis)
    v = p - a
    t = v @ d
    r = v - np.outer(t, d)
    rn = np.linalg.norm(r, axis=1)
    return t, rn, r / np.maximum(rn, 1e-12)[:, None]


def analytic(meta, p):
    """Per point: truth normal, distance to the nearest surface, to the second nearest."""
    main, branch, table = meta["main"], meta["branch"], meta.get("table")
    if abs(main["semi_axes"][0] - main["semi_axes"][1]) > 1e-9:
        raise SystemExit("ovality > 0: the main pipe is not a circular cylinder; not handled")
    dist, norm = [], []
    t, rn, n = _radial(p, main["axis_point"], main["axis_dir"])
    lo, hi = main["axis_range"]
    d = np.abs(rn - main["radius"])
    d[(t < lo - 1) | (t > hi + 1)] = np.inf
    dist.append(d)
    norm.append(n)
    t, rn, n = _radial(p, branch["axis_point"], branch["axis_dir"])
    d = np.abs(rn - branch["radius"])
    d[(t < 0) | (t > branch["length"] + 1)] = np.inf
    dist.append(d)
    norm.append(n)
    if table:
        tn = np.asarray(table["normal"]) / np.linalg.norm(table["normal"])
        d = np.abs((p - np.asarray(table["point"])) @ tn)
        dist.append(d)
        norm.append(np.broadcast_to(tn, p.shape))
    dist = np.stack(dist)
    order = np.argsort(dist, axis=0)
    idx = np.arange(len(p))
    nearest = order[0]
    truth = np.stack(norm)[nearest, idx]
    return truth, dist[nearest, idx], dist[order[1], idx]


def evaluate(meta, cloud_path, radius):
    cols = cloudio.read_any(cloud_path)
    p = cloudio.xyz(cols)
    n = cloudio.normals(cols)
    truth, d1, d2 = analytic(meta, p)
    surface = d1 <= 1.0
    finite = np.all(np.isfinite(n), axis=1)
    nn = n / np.maximum(np.linalg.norm(n, axis=1), 1e-30)[:, None]
    err = np.degrees(np.arccos(np.clip(np.abs(np.sum(nn * truth, axis=1)), 0.0, 1.0)))
    ok = surface & finite
    interior = ok & (d2 > radius)
    return {
        "points": int(len(p)),
        "surface_points": int(surface.sum()),
        "non_finite_normals": int((surface & ~finite).sum()),
        "mean_deg": float(err[ok].mean()),
        "median_deg": float(np.median(err[ok])),
        "interior_points": int(interior.sum()),
        "interior_mean_deg": float(err[interior].mean()),
    }


def main(argv):
    args = [a for a in argv if not a.startswith("--")]
    if len(args) < 2:
        sys.exit(__doc__)
    radius = 3.0
    if "--radius" in argv:
        radius = float(argv[argv.index("--radius") + 1])
        args.remove(argv[argv.index("--radius") + 1])
    meta = json.load(open(args[0]))
    r = evaluate(meta, args[1], radius)
    if "--json" in argv:
        print(json.dumps(r))
    else:
        print(
            f"{args[1]}: mean {r['mean_deg']:.3f} deg, median {r['median_deg']:.3f} deg over "
            f"{r['surface_points']} surface points ({r['non_finite_normals']} non-finite); "
            f"interior mean {r['interior_mean_deg']:.3f} deg over {r['interior_points']}"
        )


if __name__ == "__main__":
    main(sys.argv[1:])

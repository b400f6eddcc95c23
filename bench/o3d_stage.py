"""One Open3D stage on a file, the Open3D side of bench/run_peers.sh.

    python3 bench/o3d_stage.py STAGE IN.ply OUT.ply [KEY=VALUE ...]

STAGE and its parameters (lengths in the file's units, here mm):
    voxel    leaf=1.0                      voxel_down_sample
    normals  radius=3.0                    estimate_normals(KDTreeSearchParamRadius)
    sor      nb_neighbors=21 std_ratio=2   remove_statistical_outlier (keeps the inliers)
    ransac   distance=0.5 iterations=1000 probability=0.99
                                           segment_plane (writes the plane's inliers)

Open3D uses all cores by itself (OpenMP); the whole process is timed from outside, so the
`import open3d` (about 1 s) counts, as it does for anyone who scripts Open3D. The stage's
own time is printed to stderr for reference.
"""

import sys
import time

import open3d as o3d


def main(argv):
    if len(argv) < 3:
        sys.exit(__doc__)
    stage, src, dst = argv[:3]
    p = dict(a.split("=", 1) for a in argv[3:])
    pcd = o3d.io.read_point_cloud(src)
    if pcd.is_empty():
        sys.exit(f"{src}: no points read")
    t0 = time.perf_counter()
    if stage == "voxel":
        out = pcd.voxel_down_sample(float(p.get("leaf", 1.0)))
    elif stage == "normals":
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(float(p.get("radius", 3.0))))
        out = pcd
    elif stage == "sor":
        out, _ = pcd.remove_statistical_outlier(
            nb_neighbors=int(p.get("nb_neighbors", 21)),
            std_ratio=float(p.get("std_ratio", 2.0)),
        )
    elif stage == "ransac":
        _, inliers = pcd.segment_plane(
            distance_threshold=float(p.get("distance", 0.5)),
            ransac_n=3,
            num_iterations=int(p.get("iterations", 1000)),
            probability=float(p.get("probability", 0.99)),
        )
        out = pcd.select_by_index(inliers)
    else:
        sys.exit(f"unknown stage {stage!r}")
    dt = time.perf_counter() - t0
    o3d.io.write_point_cloud(dst, out, write_ascii=False, compressed=False)
    print(f"open3d {stage}: {len(pcd.points)} -> {len(out.points)} points in {dt:.3f} s",
          file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv[1:])

#!/usr/bin/env bash
# Side-by-side benchmark of seamflow's cloud stages against Open3D and PCL's command-line tools
# (issue 3, "Speed and memory"). Results go to $OUT/results.json; bench/table.py prints the
# BENCHMARKS.md table from it.
#
#   bash bench/run_peers.sh [--runs 3] [--only CASE ...] [--tools seamflow open3d pcl]
#
# Environment: OUT (default /tmp/seamflow-bench), PYTHON (default python3), SKIP_INSTALL=1.
#
# What it does:
#  1. installs the peers if missing: Open3D from PyPI (`pip install open3d`), PCL's tools from
#     Debian (`apt-get install -y pcl-tools`), numpy for the scripts;
#  2. builds seamflow (release);
#  3. writes the inputs with `seamflow synth`: a tee (DN100 main, DN50 branch, four views,
#     sigma = 0.05 mm, identity pose) of 100k and of 1M points without a table, the 1M one
#     with the table for RANSAC (the plane it finds), and the 1M cloud voxelised at 1 mm; each
#     as xyz-only float32 binary PLY (seamflow, Open3D) and binary PCD (PCL);
#  4. runs bench/bench.py: every stage with every tool, same parameters, whole process under
#     /usr/bin/time -v, tools taking turns run after run, load average before/after each case.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
OUT="${OUT:-/tmp/seamflow-bench}"
PY="${PYTHON:-python3}"
DATA="$OUT/data"
mkdir -p "$DATA"

if [[ "${SKIP_INSTALL:-0}" != 1 ]]; then
    "$PY" -c "import numpy" 2>/dev/null || "$PY" -m pip install numpy
    "$PY" -c "import open3d" 2>/dev/null || "$PY" -m pip install open3d
    if ! command -v pcl_voxel_grid >/dev/null; then
        apt-get update
        DEBIAN_FRONTEND=noninteractive apt-get install -y pcl-tools
    fi
    [[ -x /usr/bin/time ]] || { apt-get update; apt-get install -y time; }
fi

(cd "$ROOT" && cargo build --release -p seamflow-cli)
SF="$ROOT/target/release/seamflow"

synth() { # name points table
    local dir="$DATA/synth_$1"
    if [[ ! -f "$dir/scan.ply" ]]; then
        "$SF" -q synth --out "$dir" --seed 1 --set target_points="$2" --set table="$3" \
            --set pose=identity --set noise_sigma=0.05
    fi
    cp "$dir/meta.json" "$DATA/meta_$1.json"
    for ext in ply pcd; do
        [[ -f "$DATA/$1.$ext" ]] || "$PY" "$HERE/cloudio.py" convert "$dir/scan.ply" "$DATA/$1.$ext"
    done
}
synth raw100k 100000 false
synth raw1m 1000000 false
synth table1m 1000000 true
if [[ ! -f "$DATA/vox1m.ply" ]]; then
    "$SF" -q apply VoxelGrid leaf=1.0 --input "$DATA/raw1m.ply" --output "$DATA/vox1m_full.ply"
    "$PY" "$HERE/cloudio.py" convert "$DATA/vox1m_full.ply" "$DATA/vox1m.ply"
    "$PY" "$HERE/cloudio.py" convert "$DATA/vox1m_full.ply" "$DATA/vox1m.pcd"
    cp "$DATA/meta_raw1m.json" "$DATA/meta_vox1m.json"
fi

{
    echo "nproc: $(nproc)"
    lscpu | grep -m1 'Model name' || true
    free -g | awk '/Mem:/ {print "RAM: " $2 " GiB"}'
    grep PRETTY_NAME /etc/os-release || true
    "$SF" --version 2>/dev/null || true
    "$PY" -c "import open3d; print('open3d', open3d.__version__)"
    dpkg-query -W -f='pcl-tools ${Version}\n' pcl-tools 2>/dev/null || true
} | tee "$OUT/machine.txt"

"$PY" "$HERE/bench.py" --bin "$SF" --data "$DATA" --out "$OUT/results.json" "$@"
"$PY" "$HERE/table.py" "$OUT/results.json"

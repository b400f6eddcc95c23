#!/usr/bin/env bash
# The results-unchanged check of a refactoring (issue 12's "done means"): the same commands with
# the binary before and after, on inputs written once by the "before" binary, then
# bench/unchanged_diff.py to compare every output file (time fields stripped).
#
#   bash bench/unchanged.sh inputs BEFORE_BIN INPUTS            # once: suite, hold-out, joint cases
#   bash bench/unchanged.sh run BIN INPUTS OUT [REPO]           # per binary (REPO: whose graphs/)
#   python3 bench/unchanged_diff.py OUT_BEFORE OUT_AFTER        # counts; exit 1 on a difference
set -u
cmd=${1:?usage: unchanged.sh inputs BIN DIR | run BIN INPUTS OUT [REPO]}
B=$(readlink -f "${2:?binary}")
here=$(cd "$(dirname "$0")/.." && pwd)
case $cmd in
inputs)
    set -e
    I=$(mkdir -p "${3:?inputs dir}" && readlink -f "$3"); cd "$here"
    "$B" -q synth --out "$I/suite" --cases 6 --seed 7
    python3 bench/holdout.py --out "$I/holdout" --seamflow "$B"
    "$B" -q synth --out "$I/pop" --set joint=pipe_on_plate --set pose=random --set noise_sigma=0.1 --set normals=true --seed 11
    "$B" -q synth --out "$I/tee" --set joint=tee --set pose=random --set normals=true --set table=true --set noise_sigma=0.1 --seed 21
    "$B" -q synth --out "$I/dent" --set dent_depth=1.5 --set dent_width=24 --set noise_sigma=0.2 --seed 33
    "$B" -q synth --out "$I/bevel" --set bevel_angle_deg=40 --set bevel_width=2 --set view_elevation_deg=25 --set noise_sigma=0.2 --seed 36
    "$B" -q synth --out "$I/rl_pop" --config bench/synth/real_like_pipe_on_plate.json
    "$B" -q synth --out "$I/rl_saddle" --config bench/synth/real_like_pipe_on_plate.json --set joint=saddle --set clamps=0 --set table=false --set units='"mm"'
    ;;
run)
    I=$(readlink -f "${3:?inputs dir}"); O=$(mkdir -p "${4:?out dir}" && readlink -f "$4")
    cd "${5:-$here}" || exit 2
    : > "$O/exits.txt"
    r() { local name=$1; shift; "$B" -q "$@" > "$O/$name.log" 2>&1; echo "$name $?" >> "$O/exits.txt"; }
    r bench_suite bench graphs/saddle.ron graphs/saddle_beta.ron --cases "$I/suite" --out "$O/bench_suite" --jobs 1
    r bench_holdout bench graphs/saddle.ron graphs/saddle_beta.ron --cases "$I/holdout" --out "$O/bench_holdout" --jobs 1
    for c in tee_r053 lateral45_r080_s015; do for g in saddle saddle_beta; do
        r "lone_${c}_$g" run graphs/$g.ron --input "$I/suite/$c/scan.ply" --out "$O/lone/$c/$g"
    done; done
    r pop_pop run graphs/pipe_on_plate.ron --input "$I/pop/scan.ply" --out "$O/pop_pop"
    r pop_auto run graphs/auto.ron --input "$I/pop/scan.ply" --set 'normals.orient="input"' --out "$O/pop_auto"
    r tee_fillet run graphs/fillet_plates.ron --input "$I/tee/scan.ply" --set 'normals.orient="input"' --set fit.seam=0 --out "$O/tee_fillet"
    r tee_auto run graphs/auto.ron --input "$I/tee/scan.ply" --set 'normals.orient="input"' --out "$O/tee_auto"
    r dent_shapes run graphs/saddle_shapes.ron --input "$I/dent/scan.ply" --out "$O/dent_shapes"
    r bevel run graphs/saddle_bevel.ron --input "$I/bevel/scan.ply" --out "$O/bevel"
    r rl_pop run graphs/pipe_on_plate.ron --input "$I/rl_pop/scan.pcd" --out "$O/rl_pop"
    r rl_pop_omit run graphs/pipe_on_plate.ron --input "$I/rl_pop/scan.pcd" --var unobserved=omit --out "$O/rl_pop_omit"
    r rl_saddle run graphs/saddle.ron --input "$I/rl_saddle/scan.pcd" --out "$O/rl_saddle"
    find "$O" -name .seamflow.lock -delete
    echo "$(wc -l < "$O/exits.txt") runs; exit codes in $O/exits.txt"
    ;;
*) echo "unknown command $cmd" >&2; exit 2 ;;
esac

#!/bin/sh
# The unfold process against the plain cylinder unroll process, runs interleaved (issue 2's
# target: at most 2x). Usage: bench/process_ratio.sh [BUILD_DIR] [RUNS] [PLY]
# The PLY defaults to the benchmark's 651,912-point jar (relicscan_bench makes it).
set -eu
build=${1:-build/release}
runs=${2:-15}
ply=${3:-${TMPDIR:-/tmp}/relicscan-bench-jar-651912.ply}
[ -f "$ply" ] || "$build/bench/relicscan_bench" --benchmark_filter=BM_CylinderUnrollBaseline --benchmark_min_time=0.01 >/dev/null
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
ms() { echo $(( ($(date +%s%N) - $1) / 1000000 )); }
: >"$out/unfold"; : >"$out/baseline"
i=0
while [ $i -lt "$runs" ]; do
	rm -rf "$out/o"
	t=$(date +%s%N); "$build/station/relicscan" unfold "$ply" -o "$out/o" --quiet; ms $t >>"$out/unfold"
	t=$(date +%s%N); "$build/bench/relicscan_cylinder_baseline" "$ply" "$out/c.png"; ms $t >>"$out/baseline"
	i=$((i + 1))
done
stat() { sort -n "$1" | awk '{a[NR]=$1} END {printf "min %d ms, median %d ms", a[1], a[int((NR+1)/2)]}'; }
echo "relicscan unfold:            $(stat "$out/unfold")"
echo "cylinder unroll (baseline):  $(stat "$out/baseline")"
paste "$out/unfold" "$out/baseline" | awk '{printf "%.3f\n", $1 / $2}' | sort -n |
	awk '{r[NR]=$1} END {printf "ratio per pair: median %.2f (min %.2f, max %.2f)\n", r[int((NR+1)/2)], r[1], r[NR]}'

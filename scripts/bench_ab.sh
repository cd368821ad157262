#!/bin/bash
# bench_ab.sh A_BENCH B_BENCH ROUNDS FILTER: runs two builds' relicscan_bench in turn, ROUNDS times
# each (each run 3 repetitions, their median), and prints both medians, B/A and the ratio pair by
# pair. On a shared 2-core VM one run of each moves by 5 % from minute to minute; runs in turn,
# compared pair by pair, see a 2 % difference. Example:
#   scripts/bench_ab.sh ../old/build/release/bench/relicscan_bench \
#       build/release/bench/relicscan_bench 10 'BM_Unfold/'
set -eu
if [ $# -ne 4 ]; then
	echo "usage: $0 A_BENCH B_BENCH ROUNDS FILTER" >&2
	exit 2
fi
A=$1 B=$2 N=$3 F=$4
for bin in "$A" "$B"; do
	[ -x "$bin" ] || { echo "$0: not an executable: $bin" >&2; exit 2; }
done
median() {
	"$1" --benchmark_filter="$F" --benchmark_repetitions=3 --benchmark_report_aggregates_only=true 2>&1 |
		awk '/_median/ { print $2; exit }'
}
for _ in $(seq "$N"); do
	echo "A $(median "$A")"
	echo "B $(median "$B")"
done | python3 -c '
import statistics, sys
a, b = [], []
for line in sys.stdin:
    k, v = line.split()
    (a if k == "A" else b).append(float(v))
if not a or not b:
    sys.exit("no benchmark matched the filter")
r = [y / x for x, y in zip(a, b)]
print("A median %.1f  B median %.1f  B/A %.3f  pair by pair: median %.3f, %.3f to %.3f"
      % (statistics.median(a), statistics.median(b), statistics.median(b) / statistics.median(a),
         statistics.median(r), min(r), max(r)))
print("A", a)
print("B", b)
'

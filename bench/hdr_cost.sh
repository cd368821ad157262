#!/bin/sh
# The scan time HDR costs on the virtual rig (docs/performance.md): a glazed amphora of
# tests/integration (small rig, 8 views, its calibration computed once), scanned with --hdr off,
# auto, 2 and 3 in turn, ROUNDS times; prints each run's capture, views loop and total (manifest
# timings_ms), the frames grabbed per view and the process's CPU time (user + system: on a loaded
# machine the wall times move by 2x from run to run, the CPU time by a few per cent).
# SCENE: black (glazed black ware, x 0.16, specular 0.3, gloss 60: without HDR 28 % of it decodes,
# so HDR's scans also reconstruct 3.6x the points) or light (glazed light ware, specular 0.5,
# gloss 200: about as many points either way, the cost of the capture alone).
# Usage: bench/hdr_cost.sh BUILD_DIR [ROUNDS] [black|light]
set -eu
build=${1:?build dir}
rounds=${2:-2}
scene=${3:-black}
case "$scene" in
black) relic='albedo_scale = 0.16
specular = 0.3
gloss = 60' ;;
light) relic='specular = 0.5
gloss = 200' ;;
*) echo "scene: black or light" >&2; exit 2 ;;
esac
bin="$build/station/relicscan"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cat > "$dir/glazed.toml" <<TOML
[relic]
profile = [[0, 14], [6, 20], [22, 36], [40, 44], [62, 38], [78, 24], [88, 16], [100, 17]]
$relic
[rig]
preset = "small"
[scan]
views = 8
TOML
"$bin" calibrate --sim --scene "$dir/glazed.toml" -o "$dir/calib.yml" -q > /dev/null
printf '%-5s %10s %10s %10s %7s %8s %8s\n' hdr capture_ms views_ms total_ms frames cpu_s points
for r in $(seq "$rounds"); do
	for hdr in off auto 2 3; do
		/usr/bin/time -f '%U %S' -o "$dir/cpu" "$bin" scan --sim --scene "$dir/glazed.toml" \
			--calibration "$dir/calib.yml" --out "$dir/scans" --id "$hdr-$r" --hdr "$hdr" --no-unfold -q > /dev/null
		python3 - "$dir/scans/$hdr-$r/manifest.json" "$hdr" "$dir/cpu" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
t = m["timings_ms"]
u, s = map(float, open(sys.argv[3]).read().split()[-2:])
print("%-5s %10.0f %10.0f %10.0f %7d %8.2f %8d" % (sys.argv[2], t["capture"], t["views"], t["total"],
      m["capture"]["frames_grabbed_per_view"], u + s, m["points"]["final"]))
PY
	done
done

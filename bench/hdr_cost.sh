#!/bin/sh
# The scan time HDR costs on the virtual rig (docs/performance.md): the glazed black-ware amphora of
# tests/integration (small rig, 8 views, its calibration computed once), scanned with --hdr off,
# auto, 2 and 3 in turn, ROUNDS times; prints each run's capture, views loop and total (manifest
# timings_ms) and the frames grabbed per view.
# Usage: bench/hdr_cost.sh BUILD_DIR [ROUNDS]
set -eu
build=${1:?build dir}
rounds=${2:-2}
bin="$build/station/relicscan"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cat > "$dir/glazed.toml" <<'TOML'
[relic]
profile = [[0, 14], [6, 20], [22, 36], [40, 44], [62, 38], [78, 24], [88, 16], [100, 17]]
albedo_scale = 0.16
specular = 0.3
gloss = 60
[rig]
preset = "small"
[scan]
views = 8
TOML
"$bin" calibrate --sim --scene "$dir/glazed.toml" -o "$dir/calib.yml" -q > /dev/null
printf '%-5s %10s %10s %10s %7s\n' hdr capture_ms views_ms total_ms frames
for r in $(seq "$rounds"); do
	for hdr in off auto 2 3; do
		"$bin" scan --sim --scene "$dir/glazed.toml" --calibration "$dir/calib.yml" --out "$dir/scans" \
			--id "$hdr-$r" --hdr "$hdr" --no-unfold -q > /dev/null
		python3 - "$dir/scans/$hdr-$r/manifest.json" "$hdr" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
t = m["timings_ms"]
print("%-5s %10.0f %10.0f %10.0f %7d" % (sys.argv[2], t["capture"], t["views"], t["total"],
      m["capture"]["frames_grabbed_per_view"]))
PY
	done
done

#!/usr/bin/env bash
# The daemon over many scans on the virtual rig: each scan's time, the time after its last frame,
# and the daemon's resident memory (VmRSS) idle, after each scan, and its peak (VmHWM).
#   bench/daemon_scans.sh BUILD_DIR SCANS [VIEWS[,VIEWS...]] [small|default]
# (scan i takes the i-th of the views given, cyclically)
# RELICSCAN_BENCH_CONFIG: more TOML for the daemon's config (bench/archive_scans.sh: [archive]).
# e.g. bench/daemon_scans.sh build/release 20 3 small        (memory over 20 scans)
#      bench/daemon_scans.sh build/release 2 8,24 default    (8 and 24 views of the built-in jar)
set -euo pipefail
build=${1:?build dir}; scans=${2:-20}; viewList=${3:-3}; rig=${4:-small}
IFS=, read -r -a viewsOf <<< "$viewList"
views=${viewsOf[0]}
bin="$build/station/relicscan"
dir=$(mktemp -d /tmp/relicscan-daemon-bench-XXXXXX)
trap 'kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$dir"' EXIT
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
scene=""
if [ "$rig" = small ]; then
	printf '[rig]\npreset = "small"\n[scan]\nviews = %s\n' "$views" > "$dir/scene.toml"
	scene="scene = \"$dir/scene.toml\""
fi
cat > "$dir/station.toml" <<TOML
[http]
bind = "127.0.0.1"
port = $port
token_file = "$dir/token"
[storage]
state_dir = "$dir/state"
min_free_mb = 1
[sim]
$scene
[scan]
views = $views
${RELICSCAN_BENCH_CONFIG:-}
TOML
"$bin" daemon --config "$dir/station.toml" > "$dir/log" 2>&1 &
pid=$!
url="http://127.0.0.1:$port/api/v1"
until curl -sf "$url/health" > /dev/null; do sleep 0.2; done
auth="Authorization: Bearer $(cat "$dir/token")"
# The state, or "busy" while a job runs. Polled with grep, not python: on 2 cores a python start
# every 0.2 s took a tenth of a core from the scan it measures.
state() {
	local s
	s=$(curl -sf -H "$auth" "$url/status") || return 0
	if grep -q '"job":null' <<< "$s"; then grep -o '"state":"[a-z]*"' <<< "$s" | head -1 | cut -d'"' -f4; else echo busy; fi
}
t0=$(date +%s.%N)
until [ "$(state)" != busy ]; do sleep 0.5; done # the first start calibrates the rig
echo "calibration: $(python3 -c "print(round($(date +%s.%N) - $t0, 1))") s"
rss() { awk '/^VmRSS/ {print $2}' /proc/$pid/status; }
echo "idle RSS: $(rss) KiB"
for i in $(seq 1 "$scans"); do
	t=$(date +%s.%N)
	v=${viewsOf[$(( (i - 1) % ${#viewsOf[@]} ))]}
	curl -sf -H "$auth" -H 'Content-Type: application/json' -d "{\"views\": $v}" "$url/scans" > /dev/null
	sleep 0.2
	until [ "$(state)" != busy ]; do sleep 0.2; done
	[ "$(state)" = done ] || { echo "scan $i: $(state)"; tail -5 "$dir/log"; exit 1; }
	after=$(grep -o 'stored: [0-9]* ms after its last frame (commit [0-9]* ms)' "$dir/log" | tail -1 | sed 's/stored: //; s/ after its last frame//')
	id=$(ls "$dir/state/scans" | sort | tail -1)
	parts=$(python3 -c "import json; t=json.load(open('$dir/state/scans/$id/manifest.json'))['timings_ms']; l=t.get('last_view', {}); print(', '.join('%s %.0f' % (k, t.get(k, 0)) for k in ('last_view_after_its_frame', 'merge', 'write_cloud', 'unfold')) + ' ms; last view: ' + ', '.join('%s %.0f' % kv for kv in l.items()))")
	echo "scan $i ($v views): $(python3 -c "print(round($(date +%s.%N) - $t, 1))") s, $after after the last frame ($parts ms), RSS $(rss) KiB"
done
[ -z "${RELICSCAN_BENCH_CONFIG:-}" ] || echo "archive: $(curl -sf -H "$auth" "$url/status" | grep -o '"archive":{[^}]*}')"
echo "peak RSS (VmHWM): $(awk '/^VmHWM/ {print $2}' /proc/$pid/status) KiB"

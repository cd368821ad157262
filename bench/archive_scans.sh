#!/usr/bin/env bash
# The scan's own work while the archive sends (issue 22: the time after the last frame stays at
# most 1 s): bench/daemon_scans.sh with [archive] to a local `rclone serve webdav` at BWLIMIT, so
# each scan's bag is sent (and read back) while the next scan captures and processes.
#   bench/archive_scans.sh BUILD_DIR SCANS [BWLIMIT]      e.g. bench/archive_scans.sh build/release 6 1M
set -euo pipefail
build=${1:?build dir}; scans=${2:-6}; bw=${3:-1M}
dir=$(mktemp -d /tmp/relicscan-archive-bench-XXXXXX)
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
rclone serve webdav "$dir/remote" --addr "127.0.0.1:$port" --config /dev/null > "$dir/server.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; rm -rf "$dir"' EXIT
printf '[site]\ntype = webdav\nurl = http://127.0.0.1:%s\nvendor = other\n' "$port" > "$dir/rclone.conf"
RELICSCAN_BENCH_CONFIG=$(printf '[archive]\nenabled = true\nremote = "site:bench"\nrclone_config = "%s"\nbwlimit = "%s"\n' "$dir/rclone.conf" "$bw") \
	"$(dirname "$0")/daemon_scans.sh" "$build" "$scans" 3 small
echo "bags on the server: $(ls "$dir/remote/bench" 2>/dev/null | wc -l)"

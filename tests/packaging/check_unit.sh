#!/usr/bin/env bash
# The systemd unit's checks (ctest, label packaging).
#   check_unit.sh verify UNIT BINARY     systemd-analyze verify of UNIT with ExecStart's
#                                        /usr/bin/relicscan rewritten to BINARY (the build's)
#   check_unit.sh security UNIT MAX      the exposure of `systemd-analyze security --offline=true`
#                                        at most MAX
# Exit 77 (ctest: skipped) when systemd-analyze is not installed.
set -euo pipefail

mode=${1:?verify or security}
unit=${2:?the unit file}
if ! command -v systemd-analyze >/dev/null; then
	echo "SKIPPED: systemd-analyze is not installed (Debian: apt-get install systemd)"
	exit 77
fi
[ -f "$unit" ] || { echo "FAIL: no unit file $unit"; exit 1; }

case "$mode" in
verify)
	binary=$(realpath "${3:?the relicscan binary}")
	[ -x "$binary" ] || { echo "FAIL: $binary is not an executable (build the relicscan target)"; exit 1; }
	# The same file under its own name (verify derives the unit's type and name from it), with
	# only the executable's path changed: verify checks that ExecStart's program exists.
	dir=$(mktemp -d)
	trap 'rm -rf "$dir"' EXIT
	grep -q '^ExecStart=/usr/bin/relicscan ' "$unit" || { echo "FAIL: $unit has no ExecStart=/usr/bin/relicscan ..."; exit 1; }
	sed "s|^ExecStart=/usr/bin/relicscan |ExecStart=$binary |" "$unit" > "$dir/relicscan.service"
	set +e
	out=$(systemd-analyze verify --man=no "$dir/relicscan.service" 2>&1)
	rc=$?
	set -e
	[ -z "$out" ] || printf "%s\n" "$out"
	# verify exits 0 on warnings (an unknown key, a bad value ignored): any line about the unit fails.
	if [ "$rc" -ne 0 ] || printf '%s\n' "$out" | grep -q 'relicscan'; then
		echo "FAIL: systemd-analyze verify (exit $rc) complains about the unit"
		exit 1
	fi
	echo "OK: systemd-analyze verify: no complaint (ExecStart=$binary)"
	;;
security)
	max=${3:?the highest exposure allowed}
	out=$(systemd-analyze security --offline=true --no-pager "$unit" 2>&1) || true
	printf '%s\n' "$out" | grep -E '✗|Overall' || true
	level=$(printf '%s\n' "$out" | sed -n 's/^→ Overall exposure level for [^:]*: \([0-9.]*\).*/\1/p')
	if [ -z "$level" ]; then
		printf '%s\n' "$out"
		echo "FAIL: no overall exposure level in the output"
		exit 1
	fi
	if awk -v l="$level" -v m="$max" 'BEGIN { exit !(l <= m) }'; then
		echo "OK: exposure $level <= $max"
	else
		echo "FAIL: exposure $level > $max"
		exit 1
	fi
	;;
*)
	echo "unknown mode $mode"
	exit 2
	;;
esac

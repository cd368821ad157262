#!/usr/bin/env bash
# `cmake --install BUILD` into a temporary DESTDIR, then: the executable, every module of the
# build, the web page, the unit (its ExecStart and --config those of PREFIX), the udev rule and the
# default config (the source's, byte for byte) are where the daemon and systemd look for them.
#   check_install.sh BUILD SOURCE PREFIX SYSCONFDIR
set -euo pipefail
build=${1:?build dir} source=${2:?source dir} prefix=${3:?install prefix} sysconfdir=${4:?full sysconfdir}

dest=$(mktemp -d)
trap 'rm -rf "$dest"' EXIT
DESTDIR=$dest cmake --install "$build" > "$dest.log" 2>&1 || { cat "$dest.log"; rm -f "$dest.log"; echo "FAIL: cmake --install"; exit 1; }
rm -f "$dest.log"
root=$dest$prefix
fail=0
need() { # need TEST PATH WHAT
	if ! test "$1" "$2"; then
		echo "FAIL: $3: ${2#"$dest"} missing"
		fail=1
	fi
}

need -x "$root/bin/relicscan" "the executable"
modules=0
for so in "$build"/lib/relicscan/librelicscan_*.so; do
	[ -e "$so" ] || continue
	modules=$((modules + 1))
	need -f "$root/lib/relicscan/$(basename "$so")" "module $(basename "$so")"
done
[ "$modules" -gt 0 ] || { echo "FAIL: no module in $build/lib/relicscan (build everything first)"; fail=1; }
if [ -d "$source/station/web" ]; then
	while IFS= read -r f; do
		need -f "$root/share/relicscan/web/${f#"$source/station/web/"}" "web file"
	done < <(find "$source/station/web" -type f)
	need -f "$root/share/relicscan/web/index.html" "the web page"
else
	echo "note: $source/station/web does not exist yet: no web files checked"
fi
unit=$root/lib/systemd/system/relicscan.service
need -f "$unit" "the unit"
need -f "$root/lib/udev/rules.d/60-relicscan.rules" "the udev rule"
config=$dest$sysconfdir/relicscan/station.toml
need -f "$config" "the default config"
need -f "$root/share/doc/relicscan/README.md" "the README"
if [ -f "$config" ] && ! cmp -s "$config" "$source/systemd/station.toml"; then
	echo "FAIL: the installed station.toml differs from systemd/station.toml"
	fail=1
fi
if [ -f "$unit" ]; then
	want="ExecStart=$prefix/bin/relicscan daemon --config $sysconfdir/relicscan/station.toml"
	got=$(grep '^ExecStart=' "$unit")
	if [ "$got" != "$want" ]; then
		echo "FAIL: installed unit has '$got', wants '$want'"
		fail=1
	fi
	# Nothing else changed from the source.
	if ! diff <(grep -v '^ExecStart=' "$unit") <(grep -v '^ExecStart=' "$source/systemd/relicscan.service"); then
		echo "FAIL: the installed unit differs from systemd/relicscan.service beyond ExecStart"
		fail=1
	fi
fi
# The installed executable runs from its own folder, its modules found at ../lib/relicscan.
if [ -x "$root/bin/relicscan" ]; then
	if ! out=$(env -u RELICSCAN_PLUGIN_DIR "$root/bin/relicscan" --help 2>&1); then
		printf '%s\n' "$out"
		echo "FAIL: the installed relicscan --help"
		fail=1
	fi
fi
[ "$fail" -eq 0 ] && echo "OK: install tree under DESTDIR: relicscan, $modules modules, unit, udev rule, config, docs"
exit "$fail"

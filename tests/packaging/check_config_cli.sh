#!/usr/bin/env bash
# The default config through the installed command line: `relicscan daemon --config` refuses a
# copy with a misspelt key and one with a wrong type (exit 2, one line naming section and key,
# before it touches anything), and `relicscan token --config DEFAULT` gets past the config (it
# prints the token, or says the token file is not there yet: exit 4, never 2).
#   check_config_cli.sh BINARY CONFIG
set -euo pipefail
binary=${1:?relicscan binary} config=${2:?default station.toml}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
fail=0

refused() { # refused NAME SED_EXPRESSION WORD...
	local name=$1 expr=$2
	shift 2
	sed "$expr" "$config" > "$dir/$name.toml"
	cmp -s "$dir/$name.toml" "$config" && { echo "FAIL: $name: '$expr' changed nothing"; fail=1; return; }
	local rc=0
	timeout 30 "$binary" daemon --config "$dir/$name.toml" > "$dir/out" 2> "$dir/err" || rc=$?
	if [ "$rc" -ne 2 ]; then
		echo "FAIL: $name: relicscan daemon exited $rc (wants 2): $(cat "$dir/err")"
		fail=1
		return
	fi
	if [ "$(wc -l < "$dir/err")" -ne 1 ]; then
		echo "FAIL: $name: wants one line, got:"; cat "$dir/err"; fail=1; return
	fi
	for word in "$@"; do
		grep -qF -- "$word" "$dir/err" || { echo "FAIL: $name: '$word' not in: $(cat "$dir/err")"; fail=1; return; }
	done
	echo "OK: $name refused, exit 2: $(cat "$dir/err")"
}
refused misspelt 's/^port = 8080/prot = 8080/' '[http]' prot
refused wrong_type 's/^views = 24/views = "24"/' '[scan]' views
refused out_of_range 's/^cols = 36/cols = 2/' '[unfold]' cols

rc=0
"$binary" token --config "$config" > "$dir/out" 2> "$dir/err" || rc=$?
case "$rc" in
0) echo "OK: relicscan token --config $config printed a token" ;;
4)
	if grep -q 'token file' "$dir/err"; then
		echo "OK: relicscan token --config $config: the config accepted; $(cat "$dir/err")"
	else
		echo "FAIL: relicscan token exit 4 without a token-file message: $(cat "$dir/err")"; fail=1
	fi
	;;
*) echo "FAIL: relicscan token --config $config exited $rc: $(cat "$dir/err")"; fail=1 ;;
esac
exit "$fail"

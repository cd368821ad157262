#!/usr/bin/env bash
# The .deb on a fresh Debian 12: builds the package (cpack -G DEB, prefix /usr), unpacks a clean
# bookworm root (debootstrap once, then cached), installs the package there with apt (its Depends
# from the Debian mirror), then
#  1. runs `relicscan daemon --config /etc/relicscan/station.toml` as the relicscan user in the
#     chroot (no systemd) on a loopback port: the page, /api/v1/health, the token, SIGTERM;
#  2. when systemd-nspawn is there (Debian: systemd-container), boots the root with systemd in a
#     container of its own network, where the enabled unit starts at boot with the config as
#     shipped (0.0.0.0:8080): the sandbox applied to the running daemon, the page and the health
#     through it, reload, stop, and remove and purge with systemd running;
#     else removes and purges in the chroot;
# and cleans up. Run as root.
#
#   scripts/deb_smoke_test.sh [--deb FILE] [--build-dir DIR] [--port N] [--no-systemd] [--keep]
#
#   --deb FILE       test this package instead of building one
#   --build-dir DIR  where to build the package (default build/deb)
#   --port N         the chroot daemon's loopback port (default: a free one)
#   --no-systemd     skip the systemd container stage
#   --keep           leave the root in place (its path is printed)
# Environment: RELICSCAN_DEB_CACHE (default /var/cache/relicscan-deb-smoke: the base root's
# tarball and apt's downloaded packages), DEBIAN_MIRROR (default http://deb.debian.org/debian).
set -euo pipefail
if [ "$(id -u)" -ne 0 ]; then
	exec sudo --preserve-env=RELICSCAN_DEB_CACHE,DEBIAN_MIRROR,CCACHE_BASEDIR "$0" "$@"
fi
cd "$(dirname "$0")/.."
start=$(date +%s)

deb="" build_dir=build/deb port="" keep=0 systemd=1
while [ $# -gt 0 ]; do
	case "$1" in
	--deb) deb=$(realpath "$2"); shift 2 ;;
	--build-dir) build_dir=$2; shift 2 ;;
	--port) port=$2; shift 2 ;;
	--keep) keep=1; shift ;;
	--no-systemd) systemd=0; shift ;;
	*) echo "usage: $0 [--deb FILE] [--build-dir DIR] [--port N] [--no-systemd] [--keep]" >&2; exit 2 ;;
	esac
done
cache=${RELICSCAN_DEB_CACHE:-/var/cache/relicscan-deb-smoke}
mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
base=$cache/bookworm-base.tar
mkdir -p "$cache/archives/partial"

step() { printf '== [%3ds] %s\n' "$(($(date +%s) - start))" "$*"; }
fail() { echo "FAIL: $*" >&2; exit 1; }

# 1. The package.
if [ -z "$deb" ]; then
	step "building the package in $build_dir"
	mkdir -p "$build_dir"
	cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX=/usr \
		-DRELICSCAN_BUILD_TESTS=OFF -DRELICSCAN_BUILD_BENCH=OFF > "$build_dir/configure.log" 2>&1 ||
		{ cat "$build_dir/configure.log"; fail "cmake configure"; }
	cmake --build "$build_dir" -j2 > "$build_dir/build.log" 2>&1 || { tail -40 "$build_dir/build.log"; fail "build"; }
	rm -f "$build_dir"/relicscan_*.deb
	(cd "$build_dir" && cpack -G DEB > cpack.log 2>&1) || { cat "$build_dir/cpack.log"; fail "cpack"; }
	deb=$(realpath "$build_dir"/relicscan_*.deb)
fi
[ -f "$deb" ] || fail "no package $deb"
step "package $(basename "$deb") ($(du -k "$deb" | cut -f1) KiB)"
dpkg-deb --field "$deb" Depends | sed 's/^/   Depends: /'

# 2. A fresh Debian 12 root: the cached debootstrap (the default variant: what a Debian 12
# installation has), unpacked anew each time.
if [ ! -f "$base" ]; then
	command -v debootstrap >/dev/null || apt-get install -y -q --no-install-recommends debootstrap
	step "debootstrap bookworm from $mirror (once; cached in $base)"
	tmp=$(mktemp -d /var/tmp/relicscan-debootstrap.XXXXXX)
	debootstrap --cache-dir="$cache/archives" bookworm "$tmp" "$mirror" > "$cache/debootstrap.log" 2>&1 ||
		{ tail -30 "$cache/debootstrap.log"; rm -rf "$tmp"; fail "debootstrap"; }
	cat > "$tmp/etc/apt/sources.list" <<-EOF
		deb $mirror bookworm main
		deb $mirror bookworm-updates main
		deb ${mirror%/debian}/debian-security bookworm-security main
	EOF
	rm -rf "$tmp"/var/cache/apt/archives/*.deb
	chmod 0755 "$tmp"
	tar -C "$tmp" -cf "$base.part" . && mv "$base.part" "$base"
	rm -rf "$tmp"
fi
root=$(mktemp -d /var/tmp/relicscan-smoke.XXXXXX)
daemon_pid="" nspawn_pid=""
cleanup() {
	set +e
	if [ -n "$daemon_pid" ] && kill -0 "$daemon_pid" 2>/dev/null; then
		kill -TERM "$daemon_pid"; sleep 2; kill -KILL "$daemon_pid" 2>/dev/null
	fi
	if [ -n "$nspawn_pid" ] && kill -0 "$nspawn_pid" 2>/dev/null; then
		kill -TERM "$nspawn_pid"; sleep 5; kill -KILL "$nspawn_pid" 2>/dev/null
	fi
	unmount_root
	if [ "$keep" -eq 1 ]; then
		echo "kept the root in $root"
	else
		rm -rf --one-file-system "$root" "$root.boot.log"
	fi
}
unmount_root() {
	for m in var/cache/apt/archives dev/pts dev sys proc; do
		if mountpoint -q "$root/$m"; then umount -l "$root/$m"; fi
	done
}
trap cleanup EXIT
step "fresh root in $root"
tar -C "$root" -xf "$base"
chmod 0755 "$root" # it is / there (mktemp made it 0700)
mount -t proc proc "$root/proc"
mount -t sysfs -o ro sysfs "$root/sys"
mount --bind /dev "$root/dev"
mount --bind /dev/pts "$root/dev/pts"
mount --bind "$cache/archives" "$root/var/cache/apt/archives"
cp /etc/resolv.conf "$root/etc/resolv.conf"
in_root() { chroot "$root" env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin LANG=C.UTF-8 DEBIAN_FRONTEND=noninteractive "$@"; }

# 3. Install with apt: the Depends come from the mirror.
step "apt-get install ./$(basename "$deb") in the chroot"
cp "$deb" "$root/tmp/"
in_root apt-get update -q > "$root/tmp/apt.log" 2>&1 || { cat "$root/tmp/apt.log"; fail "apt-get update"; }
in_root apt-get install -y -q --no-install-recommends "/tmp/$(basename "$deb")" >> "$root/tmp/apt.log" 2>&1 ||
	{ tail -40 "$root/tmp/apt.log"; fail "apt-get install of the package"; }
step "installed ($(grep -c '^Setting up' "$root/tmp/apt.log") packages set up)"

# What postinst did: user, groups, state folder, the unit enabled.
in_root getent passwd relicscan > /dev/null || fail "no relicscan user"
for g in video render gpio; do
	in_root id -nG relicscan | tr ' ' '\n' | grep -qx "$g" || fail "relicscan is not in group $g"
done
[ "$(in_root stat -c '%U %a' /var/lib/relicscan)" = "relicscan 750" ] || fail "/var/lib/relicscan: $(in_root stat -c '%U %a' /var/lib/relicscan)"
[ -L "$root/etc/systemd/system/multi-user.target.wants/relicscan.service" ] || fail "relicscan.service not enabled"
# shellcheck disable=SC2016 # dpkg-query's own ${...}
in_root dpkg-query -W -f '${Conffiles}\n' relicscan | grep -q '/etc/relicscan/station.toml' || fail "station.toml is not a conffile"
[ -f "$root/usr/lib/systemd/system/relicscan.service" ] || fail "no unit in /usr/lib/systemd/system"
[ -f "$root/usr/share/relicscan/web/index.html" ] || fail "no web page in /usr/share/relicscan/web"
step "postinst: user relicscan (groups $(in_root id -nG relicscan)), /var/lib/relicscan 0750, unit enabled, conffile"

# 4. The daemon as the service would run it (user relicscan and its groups), on loopback.
if [ -z "$port" ]; then
	port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
fi
cp -p "$root/etc/relicscan/station.toml" "$root/tmp/station.toml.shipped"
sed -i -e "s/^bind = .*/bind = \"127.0.0.1\"/" -e "s/^port = .*/port = $port/" "$root/etc/relicscan/station.toml"
step "relicscan daemon --config /etc/relicscan/station.toml as relicscan on 127.0.0.1:$port"
chroot "$root" env -i PATH=/usr/bin:/bin HOME=/var/lib/relicscan LANG=C.UTF-8 \
	setpriv --reuid=relicscan --regid=relicscan --init-groups --inh-caps=-all --bounding-set=-all --no-new-privs -- \
	/usr/bin/relicscan daemon --config /etc/relicscan/station.toml > "$root/tmp/daemon.log" 2>&1 &
daemon_pid=$!
url=http://127.0.0.1:$port
for _ in $(seq 1 240); do
	curl -fsS -o /dev/null "$url/api/v1/health" 2>/dev/null && break
	kill -0 "$daemon_pid" 2>/dev/null || { cat "$root/tmp/daemon.log"; fail "the daemon exited"; }
	sleep 0.5
done
health=$(curl -fsS "$url/api/v1/health") || { cat "$root/tmp/daemon.log"; fail "GET /api/v1/health"; }
printf '%s' "$health" | jq -e '.ok == true' > /dev/null || fail "/api/v1/health gave $health"
step "GET /api/v1/health: $health"
curl -fsS -D "$root/tmp/page.headers" -o "$root/tmp/page.html" "$url/" || fail "GET /"
grep -qi '^content-type: text/html' "$root/tmp/page.headers" || fail "GET / is not text/html: $(cat "$root/tmp/page.headers")"
grep -qi '<!doctype html' "$root/tmp/page.html" || fail "GET / is not an HTML page"
cmp -s "$root/tmp/page.html" "$root/usr/share/relicscan/web/index.html" || fail "GET / is not /usr/share/relicscan/web/index.html"
step "GET /: the installed index.html ($(stat -c %s "$root/tmp/page.html") bytes, text/html)"
token=$(in_root /usr/bin/relicscan token --config /etc/relicscan/station.toml) || fail "relicscan token"
[ "$(in_root stat -c '%U %a' /var/lib/relicscan/token)" = "relicscan 600" ] || fail "token file: $(in_root stat -c '%U %a' /var/lib/relicscan/token)"
code=$(curl -s -o /dev/null -w '%{http_code}' "$url/api/v1/status")
[ "$code" = 401 ] || fail "GET /api/v1/status without the token: $code"
state=$(curl -fsS -H "Authorization: Bearer $token" "$url/api/v1/status" | jq -r .state) || fail "GET /api/v1/status with the token"
step "relicscan token: ${#token} characters, file 0600; /status: 401 without it, state '$state' with it"
grep -q "$token" "$root/tmp/daemon.log" && fail "the token is in the daemon's log"
stop_state=$(curl -fsS -H "Authorization: Bearer $token" "$url/api/v1/status" | jq -r .state)
t0=$(date +%s)
kill -TERM "$daemon_pid"
rc=0
wait "$daemon_pid" || rc=$?
daemon_pid=""
took=$(($(date +%s) - t0))
[ "$rc" -eq 0 ] || { cat "$root/tmp/daemon.log"; fail "the daemon exited with $rc on SIGTERM"; }
step "SIGTERM while '$stop_state': the daemon stopped in $took s, exit 0"
if [ "$took" -gt 30 ]; then
	echo "WARNING: SIGTERM took $took s while '$stop_state': under systemd TimeoutStopSec=30 would SIGKILL it"
fi

# remove keeps the config and the state; purge removes them (no scan stored) and keeps the user.
remove_and_purge() { # remove_and_purge RUNNER (in_root or in_container)
	local run=$1
	$run apt-get remove -y -q relicscan > "$root/tmp/remove.log" 2>&1 || { cat "$root/tmp/remove.log"; fail "apt-get remove"; }
	if [ ! -f "$root/etc/relicscan/station.toml" ] || [ ! -f "$root/var/lib/relicscan/token" ]; then
		fail "remove deleted the config or the state"
	fi
	[ ! -e "$root/usr/bin/relicscan" ] || fail "remove left /usr/bin/relicscan"
	$run dpkg --purge relicscan > "$root/tmp/purge.log" 2>&1 || { cat "$root/tmp/purge.log"; fail "dpkg --purge"; }
	if [ -e "$root/etc/relicscan" ] || [ -e "$root/var/lib/relicscan" ]; then
		fail "purge left /etc/relicscan or /var/lib/relicscan"
	fi
	$run getent passwd relicscan > /dev/null || fail "purge removed the relicscan user"
	step "remove: config and state kept; purge: both gone, the user kept"
}

if [ "$systemd" -eq 1 ] && ! command -v systemd-nspawn >/dev/null; then
	echo "note: no systemd-nspawn (apt-get install systemd-container): the systemd stage is skipped"
	systemd=0
fi
if [ "$systemd" -eq 0 ]; then
	remove_and_purge in_root
	echo "OK: deb smoke test passed in $(($(date +%s) - start)) s (without the systemd stage)"
	exit 0
fi

# 5. systemd: the root booted in a container with a network of its own (only lo), the config as
# shipped, the state folder the chroot's daemon left (its token and calibration).
cp -p "$root/tmp/station.toml.shipped" "$root/etc/relicscan/station.toml"
unmount_root
step "booting the root with systemd (systemd-nspawn --boot --private-network)"
systemd-nspawn --quiet --directory="$root" --boot --private-network --register=no --keep-unit \
	--console=read-only > "$root.boot.log" 2>&1 &
nspawn_pid=$!
leader=""
for _ in $(seq 1 100); do
	leader=$(ps --ppid "$nspawn_pid" -o pid= 2>/dev/null | tr -d ' ' | head -1 || true)
	[ -n "$leader" ] && break
	kill -0 "$nspawn_pid" 2>/dev/null || { cat "$root.boot.log"; fail "systemd-nspawn exited"; }
	sleep 0.1
done
[ -n "$leader" ] || fail "no container"
in_container() { nsenter --target "$leader" --mount --uts --ipc --net --pid -- env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin LANG=C.UTF-8 DEBIAN_FRONTEND=noninteractive "$@"; }
in_netns() { nsenter --target "$leader" --net -- "$@"; } # the host's curl in the container's network
journal() { in_container journalctl -u relicscan --no-pager -o cat | tail -40; }
active=""
for _ in $(seq 1 300); do
	active=$(in_container systemctl is-active relicscan 2>/dev/null || true)
	case "$active" in active | failed) break ;; esac
	sleep 0.5
done
[ "$active" = active ] || { journal; fail "relicscan.service is '$active' after boot"; }
mainpid=$(in_container systemctl show -P MainPID relicscan)
step "relicscan.service active (Type=notify: READY=1 came), MainPID $mainpid, status '$(in_container systemctl show -P StatusText relicscan)'"
# The sandbox as the kernel sees it on the running daemon.
status=$(in_container cat "/proc/$mainpid/status")
field() { printf '%s\n' "$status" | sed -n "s/^$1:[[:space:]]*//p"; }
[ "$(field Uid | cut -f1)" = "$(in_container id -u relicscan)" ] || fail "the daemon runs as uid $(field Uid)"
for g in video render gpio; do
	printf ' %s ' "$(field Groups)" | grep -q " $(in_container getent group "$g" | cut -d: -f3) " || fail "the daemon lacks group $g ($(field Groups))"
done
[ "$(field NoNewPrivs)" = 1 ] || fail "NoNewPrivs is $(field NoNewPrivs)"
[ "$(field Seccomp)" = 2 ] || fail "Seccomp is $(field Seccomp) (2: filter)"
[ "$(field CapBnd)" = 0000000000000000 ] || fail "CapBnd is $(field CapBnd)"
[ "$(field CapEff)" = 0000000000000000 ] || fail "CapEff is $(field CapEff)"
step "sandbox on the daemon: uid relicscan, groups $(field Groups), NoNewPrivs 1, seccomp filter, no capabilities"
health=$(in_netns curl -fsS http://127.0.0.1:8080/api/v1/health) || { journal; fail "GET /api/v1/health under systemd"; }
printf '%s' "$health" | jq -e '.ok == true' > /dev/null || fail "/api/v1/health under systemd gave $health"
in_netns curl -fsS -o "$root/tmp/page2.html" http://127.0.0.1:8080/ || fail "GET / under systemd"
cmp -s "$root/tmp/page2.html" "$root/usr/share/relicscan/web/index.html" || fail "GET / under systemd is not the installed page"
token=$(in_container relicscan token) || fail "relicscan token (default config)"
state=$(in_netns curl -fsS -H "Authorization: Bearer $token" http://127.0.0.1:8080/api/v1/status | jq -r .state) ||
	fail "GET /api/v1/status under systemd"
step "under systemd on 0.0.0.0:8080 (the shipped config): /api/v1/health $health, the page, /status '$state'"
in_container systemctl reload relicscan || { journal; fail "systemctl reload"; }
sleep 1
if [ "$(in_container systemctl is-active relicscan)" != active ] || [ "$(in_container systemctl show -P MainPID relicscan)" != "$mainpid" ]; then
	journal
	fail "after reload the service is not the same running daemon"
fi
# A stop while calibrating waits for the calibration (see the chroot's SIGTERM): let it end first.
t0=$(date +%s)
while [ "$state" = calibrating ] && [ $(($(date +%s) - t0)) -lt 600 ]; do
	sleep 2
	state=$(in_netns curl -fsS -H "Authorization: Bearer $token" http://127.0.0.1:8080/api/v1/status | jq -r .state)
done
[ "$state" != calibrating ] || fail "still calibrating after 600 s"
[ "$state" != failed ] || { journal; fail "the station failed under systemd"; }
step "under systemd: the station '$state' after $(($(date +%s) - t0)) s more (the first start's calibration of the virtual rig, in the sandbox)"
in_container systemctl stop relicscan || fail "systemctl stop"
result=$(in_container systemctl show -P Result relicscan)
[ "$result" = success ] || { journal; fail "stop: Result=$result"; }
if in_container journalctl -u relicscan --no-pager -o cat | grep -qF "$token"; then fail "the token is in the journal"; fi
step "reload: same MainPID; stop: Result=success; the token not in the journal"
in_container systemctl start relicscan || { journal; fail "systemctl start"; }
remove_and_purge in_container
[ "$(in_container systemctl is-active relicscan 2>/dev/null || true)" != active ] || fail "the service still runs after remove"
in_container systemctl poweroff > /dev/null 2>&1 || true
for _ in $(seq 1 60); do kill -0 "$nspawn_pid" 2>/dev/null || break; sleep 0.5; done
nspawn_pid=""
rm -f "$root.boot.log"

echo "OK: deb smoke test passed in $(($(date +%s) - start)) s"

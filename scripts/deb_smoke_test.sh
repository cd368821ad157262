#!/usr/bin/env bash
# The .deb on a fresh Debian 12: builds the package (cpack -G DEB, prefix /usr), unpacks a clean
# bookworm root (debootstrap once, then cached), installs the package there with apt (its Depends
# from the Debian mirror), runs `relicscan daemon --config /etc/relicscan/station.toml` as the
# relicscan user inside the chroot (systemd cannot run there) on a loopback port, fetches the page
# and /api/v1/health, then removes and purges the package, and cleans up. Run as root.
#
#   scripts/deb_smoke_test.sh [--deb FILE] [--build-dir DIR] [--port N] [--keep]
#
#   --deb FILE       test this package instead of building one
#   --build-dir DIR  where to build the package (default build/deb)
#   --port N         the daemon's loopback port (default: a free one)
#   --keep           leave the chroot in place (its path is printed)
# Environment: RELICSCAN_DEB_CACHE (default /var/cache/relicscan-deb-smoke: the base root's
# tarball and apt's downloaded packages), DEBIAN_MIRROR (default http://deb.debian.org/debian).
set -euo pipefail
if [ "$(id -u)" -ne 0 ]; then
	exec sudo --preserve-env=RELICSCAN_DEB_CACHE,DEBIAN_MIRROR,CCACHE_BASEDIR "$0" "$@"
fi
cd "$(dirname "$0")/.."
start=$(date +%s)

deb="" build_dir=build/deb port="" keep=0
while [ $# -gt 0 ]; do
	case "$1" in
	--deb) deb=$(realpath "$2"); shift 2 ;;
	--build-dir) build_dir=$2; shift 2 ;;
	--port) port=$2; shift 2 ;;
	--keep) keep=1; shift ;;
	*) echo "usage: $0 [--deb FILE] [--build-dir DIR] [--port N] [--keep]" >&2; exit 2 ;;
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
	tar -C "$tmp" -cf "$base.part" . && mv "$base.part" "$base"
	rm -rf "$tmp"
fi
root=$(mktemp -d /var/tmp/relicscan-smoke.XXXXXX)
daemon_pid=""
cleanup() {
	set +e
	if [ -n "$daemon_pid" ] && kill -0 "$daemon_pid" 2>/dev/null; then
		kill -TERM "$daemon_pid"; sleep 2; kill -KILL "$daemon_pid" 2>/dev/null
	fi
	for m in var/cache/apt/archives dev/pts dev sys proc; do
		mountpoint -q "$root/$m" && umount -l "$root/$m"
	done
	if [ "$keep" -eq 1 ]; then
		echo "kept the chroot in $root"
	else
		rm -rf --one-file-system "$root"
	fi
}
trap cleanup EXIT
step "fresh root in $root"
tar -C "$root" -xf "$base"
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
kill -TERM "$daemon_pid"
rc=0
wait "$daemon_pid" || rc=$?
daemon_pid=""
[ "$rc" -eq 0 ] || { cat "$root/tmp/daemon.log"; fail "the daemon exited with $rc on SIGTERM"; }
step "SIGTERM: the daemon stopped, exit 0"

# 5. remove keeps the config and the state; purge removes them (no scan stored) and keeps the user.
in_root apt-get remove -y -q relicscan > "$root/tmp/remove.log" 2>&1 || { cat "$root/tmp/remove.log"; fail "apt-get remove"; }
if [ ! -f "$root/etc/relicscan/station.toml" ] || [ ! -f "$root/var/lib/relicscan/token" ]; then
	fail "remove deleted the config or the state"
fi
[ ! -e "$root/usr/bin/relicscan" ] || fail "remove left /usr/bin/relicscan"
in_root dpkg --purge relicscan > "$root/tmp/purge.log" 2>&1 || { cat "$root/tmp/purge.log"; fail "dpkg --purge"; }
if [ -e "$root/etc/relicscan" ] || [ -e "$root/var/lib/relicscan" ]; then
	fail "purge left /etc/relicscan or /var/lib/relicscan"
fi
in_root getent passwd relicscan > /dev/null || fail "purge removed the relicscan user"
step "remove: config and state kept; purge: both gone, the user kept"

echo "OK: deb smoke test passed in $(($(date +%s) - start)) s"

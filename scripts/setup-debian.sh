#!/usr/bin/env bash
# Installs everything relicscan needs to build and test on Debian 12 (bookworm). Run as root.
set -euo pipefail
if [ "$(id -u)" -ne 0 ]; then
	exec sudo "$0" "$@"
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q --no-install-recommends \
	build-essential cmake ninja-build ccache pkg-config git \
	libeigen3-dev libpcl-dev libopencv-dev libopencv-contrib-dev \
	libcli11-dev nlohmann-json3-dev libspdlog-dev libtomlplusplus-dev libcpp-httplib-dev \
	libgtest-dev libgmock-dev libbenchmark-dev \
	libgpiod-dev libcamera-dev libdrm-dev libsystemd-dev libjpeg-dev libpng-dev libdeflate-dev \
	libssl-dev libarchive-dev libtinyobjloader-dev \
	chromium chromium-driver systemd rclone \
	clang-14 libclang-rt-14-dev

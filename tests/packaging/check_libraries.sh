#!/bin/sh
# check_libraries.sh RELICSCAN: the executable loads at start-up only the libraries its own code
# calls. A library pulled in by accident (an Eigen template used without its header, resolved by
# the copy libpcl_features exports) costs every run its relocations: libpcl_features alone has
# 116,000 and took `relicscan --version` from 7 to 37 ms (docs/performance.md).
# Exit 77 (skipped) without readelf.
set -u
bin=$1
command -v readelf >/dev/null 2>&1 || { echo "readelf not installed: skipped"; exit 77; }
needed=$(readelf -d "$bin" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p')
[ -n "$needed" ] || { echo "no NEEDED entries read from $bin"; exit 1; }
status=0
# The station's libraries are in librelicscan_station.so (loaded by the station's commands); the
# PCD reader in librelicscan_pcd.so; PCL's features, filters and registration are never called.
for lib in libpcl_features libpcl_filters libpcl_io libpcl_registration libpcl_sample_consensus \
	libopencv_calib3d libopencv_imgcodecs libopencv_structured_light libopencv_objdetect \
	libcpp-httplib libgpiod libdrm libarchive libsystemd libtomlplusplus libcamera libssl; do
	if echo "$needed" | grep -q "^$lib\."; then
		echo "$bin needs $lib at start-up, which its code does not call"
		status=1
	fi
done
[ $status = 0 ] && echo "$(echo "$needed" | wc -l) libraries needed, none of the forbidden ones"
exit $status

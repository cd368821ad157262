# Installing the station and packaging it as a .deb.
#
# `cmake --install` puts, beside the executable (bin/) and the modules (lib/relicscan/), installed
# by their own rules:
#   share/relicscan/web/            the web page (station/web/)
#   lib/systemd/system/             relicscan.service (ExecStart and --config follow the prefix)
#   lib/udev/rules.d/               60-relicscan.rules (the GPIO chips to the gpio group)
#   <sysconfdir>/relicscan/         station.toml, the default config (/etc/relicscan with prefix /usr)
#   share/doc/relicscan/            README.md, api.md
#
# The .deb: configure with -DCMAKE_INSTALL_PREFIX=/usr, build, then `cpack -G DEB` in the build
# folder (scripts/deb_smoke_test.sh does it and tries the package in a fresh Debian 12 root).
include(GNUInstallDirs)

set(RELICSCAN_SYSTEMD_SOURCE_DIR ${PROJECT_SOURCE_DIR}/systemd)
set(RELICSCAN_CONFIG_INSTALL_DIR ${CMAKE_INSTALL_FULL_SYSCONFDIR}/relicscan)

# The web page: plain files, no build step. The daemon finds them at ../share/relicscan/web from
# its executable (or in the source tree when run from a build).
if(EXISTS ${PROJECT_SOURCE_DIR}/station/web)
	install(DIRECTORY ${PROJECT_SOURCE_DIR}/station/web/ DESTINATION ${CMAKE_INSTALL_DATADIR}/relicscan/web)
else()
	message(STATUS "relicscan: station/web/ not there yet: the web page is not installed")
endif()

# The unit as written (systemd/relicscan.service names /usr/bin and /etc, the package's paths),
# with the paths of this prefix.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${RELICSCAN_SYSTEMD_SOURCE_DIR}/relicscan.service)
file(READ ${RELICSCAN_SYSTEMD_SOURCE_DIR}/relicscan.service RELICSCAN_UNIT)
string(REPLACE "/usr/bin/relicscan " "${CMAKE_INSTALL_FULL_BINDIR}/relicscan " RELICSCAN_UNIT "${RELICSCAN_UNIT}")
string(REPLACE "/etc/relicscan/station.toml" "${RELICSCAN_CONFIG_INSTALL_DIR}/station.toml" RELICSCAN_UNIT "${RELICSCAN_UNIT}")
file(GENERATE OUTPUT ${CMAKE_BINARY_DIR}/systemd/relicscan.service CONTENT "${RELICSCAN_UNIT}")
install(FILES ${CMAKE_BINARY_DIR}/systemd/relicscan.service DESTINATION lib/systemd/system)
install(FILES ${RELICSCAN_SYSTEMD_SOURCE_DIR}/60-relicscan.rules DESTINATION lib/udev/rules.d)
install(FILES ${RELICSCAN_SYSTEMD_SOURCE_DIR}/station.toml DESTINATION ${RELICSCAN_CONFIG_INSTALL_DIR})
install(FILES ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/docs/api.md
	DESTINATION ${CMAKE_INSTALL_DOCDIR})

# The .deb.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME relicscan)
set(CPACK_PACKAGE_VENDOR "relicscan")
set(CPACK_PACKAGE_CONTACT "relicscan maintainers <relicscan@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "field scan station for archaeology: turntable, structured light, unfolding")
set(CPACK_PACKAGING_INSTALL_PREFIX ${CMAKE_INSTALL_PREFIX})
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_RELEASE 1)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
# The long description (CPack puts the summary above it and indents its lines).
set(CPACK_DEBIAN_PACKAGE_DESCRIPTION "relicscan runs a scan station: a relic on a GPIO-driven turntable, structured light
from a DRM/KMS projector, a V4L2 or libcamera camera. It reconstructs a point cloud and unfolds
the relic's surface into a flat, metric image of its decoration. The relicscan service serves
an HTTP API and a web page with the unfolding's controls; as installed it runs on the virtual
rig (see /etc/relicscan/station.toml).")
# The libraries' packages from dpkg-shlibdeps, over the executable and the modules; adduser for
# postinst.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "adduser")
# The IPA modules of libcamera's ISP pipelines (Raspberry Pi, rkisp1, ...); UVC cameras need none;
# rclone for [archive] (the sync to the project's storage); avahi-daemon for the page's name on the
# site network ([station] avahi_service).
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "libcamera-ipa, rclone, avahi-daemon")
# Maintainer scripts (systemd/deb/) and the config as a conffile (dpkg keeps the administrator's
# changes on upgrade and asks when both changed).
set(RELICSCAN_DEB_CONTROL_DIR ${CMAKE_BINARY_DIR}/deb-control)
file(GENERATE OUTPUT ${RELICSCAN_DEB_CONTROL_DIR}/conffiles CONTENT "${RELICSCAN_CONFIG_INSTALL_DIR}/station.toml\n")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
	${RELICSCAN_SYSTEMD_SOURCE_DIR}/deb/postinst
	${RELICSCAN_SYSTEMD_SOURCE_DIR}/deb/prerm
	${RELICSCAN_SYSTEMD_SOURCE_DIR}/deb/postrm
	${RELICSCAN_DEB_CONTROL_DIR}/conffiles)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
if(NOT CMAKE_INSTALL_PREFIX STREQUAL "/usr")
	message(STATUS "relicscan: CMAKE_INSTALL_PREFIX is ${CMAKE_INSTALL_PREFIX}; the .deb wants /usr")
endif()
include(CPack)

# The station's packaging: the systemd unit, the install tree and (once the daemon reads it) the
# default config. Label packaging; a test skips (exit 77) when its tool is not installed.
include(GNUInstallDirs)
set(RELICSCAN_UNIT_SOURCE ${PROJECT_SOURCE_DIR}/systemd/relicscan.service)

# systemd-analyze verify of the unit as written, with only ExecStart's /usr/bin/relicscan
# rewritten to the build's binary (verify needs the program to exist).
add_test(NAME packaging.unit_verify
	COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_unit.sh verify ${RELICSCAN_UNIT_SOURCE} $<TARGET_FILE:relicscan>)
# The sandbox: `systemd-analyze security --offline=true` exposure at most 4.0 (issue 10).
add_test(NAME packaging.unit_security
	COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_unit.sh security ${RELICSCAN_UNIT_SOURCE} 4.0)
# `cmake --install` into a DESTDIR: every file in place, the unit's paths those of the prefix,
# and the installed executable finding its installed modules.
add_test(NAME packaging.install_tree
	COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_install.sh ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR}
		${CMAKE_INSTALL_PREFIX} ${CMAKE_INSTALL_FULL_SYSCONFDIR})
# The executable's start-up: only the libraries its code calls (check_libraries.sh says why).
add_test(NAME packaging.startup_libraries
	COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_libraries.sh $<TARGET_FILE:relicscan>)
set_tests_properties(packaging.unit_verify packaging.unit_security packaging.install_tree
	packaging.startup_libraries
	PROPERTIES LABELS packaging SKIP_RETURN_CODE 77 TIMEOUT 120)

# The default config through the daemon's own checker (station_config.cpp).
find_package(tomlplusplus REQUIRED)
add_executable(packaging_tests default_config_test.cpp)
target_link_libraries(packaging_tests PRIVATE relicscan::station relicscan_test_support tomlplusplus::tomlplusplus)
target_include_directories(packaging_tests PRIVATE ${PROJECT_SOURCE_DIR}/station/src)
target_compile_definitions(packaging_tests PRIVATE RELICSCAN_DEFAULT_CONFIG="${PROJECT_SOURCE_DIR}/systemd/station.toml")
gtest_discover_tests(packaging_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS packaging)
# The same file through the executable's own command line (exit codes and the one-line message).
add_test(NAME packaging.default_config_cli
	COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_config_cli.sh $<TARGET_FILE:relicscan> ${PROJECT_SOURCE_DIR}/systemd/station.toml)
set_tests_properties(packaging.default_config_cli PROPERTIES LABELS packaging TIMEOUT 120)

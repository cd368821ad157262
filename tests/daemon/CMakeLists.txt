# The station daemon: a real `relicscan daemon` process on the virtual rig over HTTP on loopback
# (daemon_api_test, daemon_crash_test), and the Station in this process with mock devices
# (station_test).
pkg_check_modules(RELICSCAN_HTTPLIB_TESTS REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(LibArchive REQUIRED)
find_package(OpenSSL REQUIRED)
add_executable(daemon_tests daemon_harness.cpp daemon_api_test.cpp daemon_connection_test.cpp daemon_crash_test.cpp
	daemon_hardening_test.cpp daemon_archive_test.cpp
	station_test.cpp daemon_record_test.cpp sherd_api_test.cpp daemon_sherd_scan_test.cpp)
target_include_directories(daemon_tests PRIVATE ${CMAKE_SOURCE_DIR}/station/src ${CMAKE_SOURCE_DIR}/tests/integration)
target_link_libraries(daemon_tests PRIVATE relicscan::station relicscan::sim relicscan_test_support
	PkgConfig::RELICSCAN_HTTPLIB_TESTS LibArchive::LibArchive OpenSSL::SSL OpenSSL::Crypto PNG::PNG)
target_compile_definitions(daemon_tests PRIVATE
	RELICSCAN_DAEMON_TEST_CACHE="${CMAKE_CURRENT_BINARY_DIR}/rig-calibration")
add_dependencies(daemon_tests relicscan relicscan_station_module)
gtest_discover_tests(daemon_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS daemon TIMEOUT 1800)

# The web page in headless Chromium against the daemon on the virtual rig (label web).
# cpp-httplib is a compiled library on Debian 12 (libcpp-httplib.so, its pkg-config file carries
# the OpenSSL/zlib/brotli defines the header must be compiled with).
pkg_check_modules(RELICSCAN_WEB_HTTPLIB QUIET IMPORTED_TARGET cpp-httplib)
if(NOT RELICSCAN_WEB_HTTPLIB_FOUND)
	message(STATUS "tests/web: cpp-httplib not found (libcpp-httplib-dev): the web page test is not built")
	return()
endif()

add_executable(web_page_test page_test.cpp)
target_link_libraries(web_page_test PRIVATE PkgConfig::RELICSCAN_WEB_HTTPLIB nlohmann_json::nlohmann_json
	relicscan_test_support relicscan::station relicscan::sim)
# The sherd's scan is staged with the scan store (station/src/scan_store.h) and core's unfolding.
# The scanned sherd's truth: tests/integration/sherd_truth.h and the virtual rig's scene.
target_include_directories(web_page_test PRIVATE ${CMAKE_SOURCE_DIR}/station/src ${CMAKE_SOURCE_DIR}/tests/integration)
target_compile_definitions(web_page_test PRIVATE
	RELICSCAN_WEB_ROOT="${CMAKE_SOURCE_DIR}/station/web"
	RELICSCAN_WEB_ARTIFACTS="${CMAKE_CURRENT_BINARY_DIR}/artifacts")
# The test runs the daemon: build it first.
add_dependencies(web_page_test relicscan)
gtest_discover_tests(web_page_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS web TIMEOUT 1800)

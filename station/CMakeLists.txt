# The command-line front end and the daemon. One executable with subcommands.
# The daemon's config (toml++), token and crash-safe scan store (OpenSSL's SHA-256 and
# constant-time compare, libarchive's tar).
find_package(tomlplusplus REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(LibArchive REQUIRED)
add_library(relicscan_station
	src/cli_common.cpp
	src/cmd_unfold.cpp
	src/cmd_demo.cpp
	src/cmd_hw_check.cpp
	src/cmd_calibrate.cpp
	src/cmd_scan.cpp
	src/scan_job.cpp
	src/scan_session.cpp
	src/station_config.cpp
	src/scan_store.cpp
	src/station.cpp
	src/http_api.cpp
	src/http_connection.cpp
	src/cmd_daemon.cpp
	src/bagit.cpp
	src/find_record.cpp
	src/cmd_labels.cpp
	src/cmd_export.cpp
	src/archive_sync.cpp
	src/avahi_service.cpp)
add_library(relicscan::station ALIAS relicscan_station)
target_include_directories(relicscan_station PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relicscan_station PUBLIC relicscan::core relicscan::drivers relicscan::sim CLI11::CLI11
	PRIVATE opencv_core opencv_imgproc opencv_objdetect opencv_wechat_qrcode tomlplusplus::tomlplusplus OpenSSL::Crypto LibArchive::LibArchive)
target_include_directories(relicscan_station SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# The daemon: cpp-httplib (Debian builds it as a library, with OpenSSL: its pkg-config flags must
# be the ones the library was built with), libsystemd (sd_notify, the watchdog).
pkg_check_modules(RELICSCAN_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
pkg_check_modules(RELICSCAN_SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
# OpenSSL directly too: http_connection.cpp runs the TLS handshake and records on cpp-httplib's SSL_CTX.
find_package(OpenSSL REQUIRED)
target_link_libraries(relicscan_station PRIVATE PkgConfig::RELICSCAN_HTTPLIB PkgConfig::RELICSCAN_SYSTEMD
	OpenSSL::SSL OpenSSL::Crypto)
target_compile_definitions(relicscan_station PRIVATE RELICSCAN_VERSION="${PROJECT_VERSION}"
	RELICSCAN_SOURCE_WEB_DIR="${CMAKE_CURRENT_SOURCE_DIR}/web")

# The station's commands as a module (see main.cpp): the executable links only the objects of
# unfold and demo from the library above, and --as-needed keeps the rest of its libraries out.
add_library(relicscan_station_module MODULE src/station_module.cpp)
set_target_properties(relicscan_station_module PROPERTIES OUTPUT_NAME relicscan_station)
target_link_libraries(relicscan_station_module PRIVATE relicscan::station)
relicscan_plugin(relicscan_station_module)

add_executable(relicscan src/main.cpp)
target_link_libraries(relicscan PRIVATE relicscan::station)
add_dependencies(relicscan relicscan_station_module)
install(TARGETS relicscan RUNTIME DESTINATION bin)

add_executable(station_tests cli_unfold_test.cpp)
target_link_libraries(station_tests PRIVATE relicscan::core relicscan_test_support ${OpenCV_LIBS})
target_include_directories(station_tests SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
add_dependencies(station_tests relicscan)
gtest_discover_tests(station_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS station)

# The daemon's config, token and crash-safe scan store (no executable needed).
find_package(OpenSSL REQUIRED)
find_package(LibArchive REQUIRED)
add_executable(station_store_tests station_config_test.cpp scan_store_test.cpp bagit_test.cpp archive_config_test.cpp
	find_record_test.cpp)
add_dependencies(station_store_tests relicscan)
target_link_libraries(station_store_tests PRIVATE relicscan::station relicscan_test_support OpenSSL::Crypto
	LibArchive::LibArchive)
target_include_directories(station_store_tests PRIVATE ${CMAKE_SOURCE_DIR}/station/src)
gtest_discover_tests(station_store_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS station)

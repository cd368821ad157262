add_executable(integration_tests
	sim_scan_test.cpp
	scan_session_test.cpp
	colour_test.cpp
	decorated_amphora_test.cpp
	sherd_scan_test.cpp)
target_include_directories(integration_tests PRIVATE ${CMAKE_SOURCE_DIR}/station/src)
target_link_libraries(integration_tests PRIVATE relicscan::station relicscan::sim relicscan_test_support)
gtest_discover_tests(integration_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration)

# The issue's 24-view scans: ctest -L long (not in the test workflow: 40 s - 2 min).
add_executable(integration_long_tests capture_long_test.cpp)
target_include_directories(integration_long_tests PRIVATE ${CMAKE_SOURCE_DIR}/station/src)
target_link_libraries(integration_long_tests PRIVATE relicscan::station relicscan::sim relicscan_test_support)
gtest_discover_tests(integration_long_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS long)

add_executable(drivers_tests
	factory_test.cpp
	turntable_test.cpp
	mock_test.cpp
	step_planner_test.cpp
	step_executor_test.cpp
	button_debouncer_test.cpp
	gpio_test.cpp
	v4l2_test.cpp
	drm_test.cpp
	libcamera_test.cpp
	inventory_test.cpp
	hw_check_test.cpp)
target_link_libraries(drivers_tests PRIVATE relicscan::drivers JPEG::JPEG relicscan_test_support)
add_dependencies(drivers_tests relicscan)
gtest_discover_tests(drivers_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS drivers)

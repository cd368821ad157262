add_executable(sl_tests
	pattern_set_test.cpp
	decode_test.cpp
	calibration_real_test.cpp
	calibration_sim_test.cpp
	sim_devices_test.cpp
	merge_views_test.cpp
	neighbour_distances_test.cpp
	camera_model_direct_test.cpp
	calibration_io_direct_test.cpp
	calibration_direct_test.cpp
	merge_direct_test.cpp
	reflectance_test.cpp
	exposure_plan_test.cpp
	sim_capture_test.cpp)
target_link_libraries(sl_tests PRIVATE relicscan::core relicscan::sim relicscan_test_support relicscan::pcl ${OpenCV_LIBS})
target_include_directories(sl_tests SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
gtest_discover_tests(sl_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS sl)

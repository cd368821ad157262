add_executable(core_tests
	cloud_io_test.cpp
	atomic_dir_test.cpp
	unfold_test.cpp
	development_test.cpp
	projection_test.cpp
	grid_test.cpp
	ends_test.cpp
	filter_test.cpp
	distortion_test.cpp
	base_profile_test.cpp
	sections_test.cpp
	splat_test.cpp
	parts_test.cpp
	plan_test.cpp
	evidence_test.cpp
	axis_test.cpp
	bspline_test.cpp
	raster_test.cpp
	plugin_test.cpp
	fast_math_test.cpp
	png_test.cpp
	png_deflate_test.cpp
	counting_sort_test.cpp
	robust_test.cpp
	mesh_test.cpp
	section_fit_test.cpp
	unfold_options_direct_test.cpp
	atomic_dir_direct_test.cpp
	png_writer_direct_test.cpp
	cloud_io_direct_test.cpp
	unfold_outputs_direct_test.cpp
	sherd_faces_test.cpp
	sherd_axis_test.cpp
	sherd_development_test.cpp
	profile_drawing_test.cpp
	pieces_test.cpp
	sherd_heldout_test.cpp
	xml_escape_test.cpp)
target_link_libraries(core_tests PRIVATE relicscan::core relicscan_test_support PNG::PNG ZLIB::ZLIB)
# counting_sort.h and png_deflate.h are the unfolding's own headers (not installed).
target_include_directories(core_tests PRIVATE ${CMAKE_SOURCE_DIR}/core/unfold/src)
gtest_discover_tests(core_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS core)

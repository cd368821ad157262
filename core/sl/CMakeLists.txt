target_sources(relicscan_core PRIVATE
	src/camera_model.cpp
	src/pattern_set.cpp
	src/decode.cpp
	src/triangulate.cpp
	src/calibration_io.cpp
	src/calibrate_camera.cpp
	src/calibrate_projector.cpp
	src/turntable_axis.cpp
	src/procam_calibration.cpp
	src/merge_views.cpp
	src/reflectance.cpp
	src/neighbour_distances.cpp
	src/image_io.cpp
	src/exposure_plan.cpp)
target_include_directories(relicscan_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# sqrt without errno handling and if-converted float compares, so that the per-row loops vectorise.
set_source_files_properties(src/decode.cpp TARGET_DIRECTORY relicscan_core PROPERTIES
	COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
target_link_libraries(relicscan_core PRIVATE opencv_calib3d)
# GCC 12 takes Eigen's packet loads of a 3-vector in PCL 1.13's symmetric point-to-plane estimation
# (pcl/registration, instantiated by the ICP here) for reads past it: a false -Warray-bounds in
# PCL's and Eigen's headers, the build's only one.
set_source_files_properties(src/merge_views.cpp TARGET_DIRECTORY relicscan_core PROPERTIES
	COMPILE_OPTIONS "-Wno-array-bounds")

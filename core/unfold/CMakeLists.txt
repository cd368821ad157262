target_sources(relicscan_core PRIVATE
	src/bspline.cpp
	src/axis_estimation.cpp
	src/prime_meridian.cpp
	src/section_fit.cpp
	src/unfold.cpp
	src/development.cpp
	src/projection.cpp
	src/grid.cpp
	src/ends.cpp
	src/filter.cpp
	src/distortion.cpp
	src/meridian_polyline.cpp
	src/base_profile.cpp
	src/sections.cpp
	src/plan.cpp
	src/parts.cpp
	src/splat.cpp
	src/raster.cpp
	src/png_writer.cpp
	src/png_deflate.cpp
	src/unfold_outputs.cpp
	src/sherd_faces.cpp
	src/sherd_axis.cpp
	src/fragment_outputs.cpp
	src/sherd_normals.cpp
	src/sherd_record.cpp
	src/profile_drawing.cpp
	src/pieces.cpp)
target_include_directories(relicscan_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# Floating-point operations do not trap here and nothing reads errno after a square root, so
# GCC may compute both sides of a select and vectorise the per-point and per-pixel loops that
# have conditions or square roots in them (the radius and angle of every point: 5 x faster).
# Results are unchanged: no reassociation, no fast-math.
set_source_files_properties(src/unfold.cpp src/development.cpp src/projection.cpp src/grid.cpp src/ends.cpp src/filter.cpp src/distortion.cpp src/meridian_polyline.cpp src/base_profile.cpp src/sections.cpp src/plan.cpp src/parts.cpp src/splat.cpp src/raster.cpp src/png_writer.cpp src/png_deflate.cpp src/prime_meridian.cpp
	src/section_fit.cpp src/axis_estimation.cpp src/bspline.cpp src/sherd_axis.cpp src/sherd_faces.cpp TARGET_DIRECTORY relicscan_core
	PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")

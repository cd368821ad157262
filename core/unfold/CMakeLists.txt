target_sources(relicscan_core PRIVATE
	src/bspline.cpp
	src/axis_estimation.cpp
	src/prime_meridian.cpp
	src/section_fit.cpp
	src/unfold.cpp
	src/raster.cpp
	src/png_deflate.cpp
	src/unfold_outputs.cpp)
target_include_directories(relicscan_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)

target_sources(relicscan_core PRIVATE
	src/camera_model.cpp
	src/pattern_set.cpp
	src/decode.cpp)
target_include_directories(relicscan_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)

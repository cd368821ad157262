target_sources(relicscan_core PRIVATE
	src/cloud_io.cpp
	src/ply_reader.cpp
	src/ply_writer.cpp)
target_include_directories(relicscan_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)

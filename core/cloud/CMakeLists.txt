target_sources(relicscan_core PRIVATE
	src/cloud_io.cpp
	src/ply_reader.cpp
	src/ply_writer.cpp
	src/mesh_sampling.cpp
	src/units.cpp)
find_package(tinyobjloader REQUIRED GLOBAL) # GLOBAL: the static library's consumers link it too
target_link_libraries(relicscan_core PRIVATE tinyobjloader::tinyobjloader)
target_include_directories(relicscan_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)

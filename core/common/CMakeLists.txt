target_sources(relicscan_core PRIVATE
	src/status.cpp
	src/log.cpp
	src/atomic_dir.cpp
	src/heap.cpp
	src/plugin.cpp
	src/parallel.cpp
	src/xml_escape.cpp)
target_include_directories(relicscan_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
set_source_files_properties(src/plugin.cpp TARGET_DIRECTORY relicscan_core PROPERTIES COMPILE_DEFINITIONS RELICSCAN_BUILD_PLUGIN_DIR="${RELICSCAN_PLUGIN_BUILD_DIR}")

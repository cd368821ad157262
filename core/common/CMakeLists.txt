target_sources(relicscan_core PRIVATE
	src/status.cpp
	src/log.cpp
	src/atomic_dir.cpp
	src/heap.cpp)
target_include_directories(relicscan_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)

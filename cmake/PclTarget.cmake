# PCL 1.13's CMake config exports plain variables; wrap them in one imported target so that only
# the targets (and through PRIVATE linkage, only the .cpp files) that need PCL see its headers.
if(NOT TARGET relicscan::pcl)
	add_library(relicscan_pcl INTERFACE)
	target_include_directories(relicscan_pcl SYSTEM INTERFACE ${PCL_INCLUDE_DIRS})
	target_link_libraries(relicscan_pcl INTERFACE ${PCL_LIBRARIES})
	target_compile_definitions(relicscan_pcl INTERFACE ${PCL_DEFINITIONS})
	add_library(relicscan::pcl ALIAS relicscan_pcl)
endif()

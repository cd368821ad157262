# librelicscan_pcd: the PCD reader module (PCL's I/O), loaded by readCloud on the first .pcd.
add_library(relicscan_pcd MODULE src/pcd_plugin.cpp)
target_include_directories(relicscan_pcd PRIVATE ${CMAKE_SOURCE_DIR}/core/cloud/include ${CMAKE_SOURCE_DIR}/core/common/include)
target_link_libraries(relicscan_pcd PRIVATE relicscan::pcl Eigen3::Eigen)
relicscan_plugin(relicscan_pcd)
add_dependencies(relicscan_core relicscan_pcd)

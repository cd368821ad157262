# relicscan_core: pure computation (no hardware). Each subfolder adds its sources to this one library.
add_library(relicscan_core)
add_library(relicscan::core ALIAS relicscan_core)
target_link_libraries(relicscan_core
	PUBLIC Eigen3::Eigen spdlog::spdlog nlohmann_json::nlohmann_json Threads::Threads
	PRIVATE relicscan::pcl opencv_core opencv_imgproc PNG::PNG PkgConfig::RELICSCAN_LIBDEFLATE)
target_include_directories(relicscan_core SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(relicscan_core PRIVATE ${CMAKE_DL_LIBS})

add_subdirectory(common)
add_subdirectory(cloud)
add_subdirectory(unfold)
add_subdirectory(sl)
add_subdirectory(pcd)

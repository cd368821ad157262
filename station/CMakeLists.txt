# The command-line front end and (later) the daemon. One executable with subcommands.
add_library(relicscan_station
	src/cli_common.cpp
	src/cmd_unfold.cpp
	src/cmd_demo.cpp
	src/cmd_hw_check.cpp
	src/cmd_calibrate.cpp
	src/cmd_scan.cpp
	src/scan_job.cpp
	src/scan_session.cpp)
add_library(relicscan::station ALIAS relicscan_station)
target_include_directories(relicscan_station PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relicscan_station PUBLIC relicscan::core relicscan::drivers relicscan::sim CLI11::CLI11 PRIVATE opencv_core)
target_include_directories(relicscan_station SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

add_executable(relicscan src/main.cpp)
target_link_libraries(relicscan PRIVATE relicscan::station)
install(TARGETS relicscan RUNTIME DESTINATION bin)

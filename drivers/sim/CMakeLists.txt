# relicscan_sim: the virtual scan rig (scene, relic geometry, ray casting, rendering). The thin
# adapters to the driver interfaces live beside it.
add_library(relicscan_sim
	src/scene.cpp
	src/relic_surface.cpp
	src/sherd_surface.cpp
	src/virtual_rig.cpp
	src/sim_calibration.cpp
	src/sim_devices.cpp)
add_library(relicscan::sim ALIAS relicscan_sim)
target_include_directories(relicscan_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(relicscan_sim SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(relicscan_sim PUBLIC relicscan::core relicscan_drivers PRIVATE opencv_core opencv_imgproc)

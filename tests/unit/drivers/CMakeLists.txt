add_executable(drivers_tests
	factory_test.cpp
	turntable_test.cpp
	mock_test.cpp
	step_planner_test.cpp
	step_executor_test.cpp
	button_debouncer_test.cpp
	gpio_test.cpp
	v4l2_test.cpp
	drm_test.cpp
	libcamera_test.cpp
	inventory_test.cpp
	hw_check_test.cpp
	settle_test.cpp)
target_link_libraries(drivers_tests PRIVATE relicscan::drivers JPEG::JPEG relicscan_test_support)
add_dependencies(drivers_tests relicscan)
gtest_discover_tests(drivers_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS drivers)

# The real libgpiod and gpiod_chip.cpp over a fake of the GPIO character device (uAPI v1): the
# shim's open/close/ioctl/stat/lstat/access/scandir are exported from the executable, so they
# take precedence over libc's for libgpiod.so as well. Allocation counting replaces malloc: not
# under the sanitizers, which bring their own.
if(RELICSCAN_WITH_GPIOD)
	add_executable(drivers_gpio_uapi_tests
		gpio_uapi/gpio_uapi_test.cpp
		gpio_uapi/fake_gpio_uapi.cpp
		gpio_uapi/uapi_shim.c)
	set_target_properties(drivers_gpio_uapi_tests PROPERTIES ENABLE_EXPORTS ON)
	if(RELICSCAN_SANITIZE)
		target_compile_definitions(drivers_gpio_uapi_tests PRIVATE RELICSCAN_NO_MALLOC_COUNT)
	endif()
	target_link_libraries(drivers_gpio_uapi_tests PRIVATE relicscan::drivers relicscan_test_support ${CMAKE_DL_LIBS})
	gtest_discover_tests(drivers_gpio_uapi_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS drivers)
endif()

# The real libdrm, drm_device.cpp and drm_projector.cpp over a fake of a DRM/KMS card's kernel
# interface: the shim's open/openat/close/ioctl/mmap/munmap are exported from the executable, so
# they take precedence over libc's for libdrm.so and libstdc++.so as well (and over the
# sanitizers' interceptors: the fallbacks are raw system calls).
if(RELICSCAN_WITH_DRM)
	add_executable(drivers_drm_uapi_tests
		drm_uapi/drm_uapi_test.cpp
		drm_uapi/fake_drm_uapi.cpp
		drm_uapi/drm_shim.c)
	set_target_properties(drivers_drm_uapi_tests PROPERTIES ENABLE_EXPORTS ON)
	target_include_directories(drivers_drm_uapi_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
	target_link_libraries(drivers_drm_uapi_tests PRIVATE relicscan::drivers relicscan_test_support
		PkgConfig::RELICSCAN_LIBDRM)
	gtest_discover_tests(drivers_drm_uapi_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS drivers)
endif()

# libcamera_session.cpp's libcamera-typed logic (libcamera_controls.cpp) on the real libcamera:
# no camera is needed for control lists, statuses and plane layouts.
if(RELICSCAN_WITH_LIBCAMERA)
	add_executable(drivers_libcamera_tests libcamera_controls_test.cpp
		${PROJECT_SOURCE_DIR}/drivers/libcamera/src/libcamera_controls.cpp)
	target_include_directories(drivers_libcamera_tests PRIVATE ${PROJECT_SOURCE_DIR}/drivers/libcamera/src
		${PROJECT_SOURCE_DIR}/drivers/libcamera/include)
	target_link_libraries(drivers_libcamera_tests PRIVATE relicscan_drivers_common relicscan_test_support
		PkgConfig::RELICSCAN_LIBCAMERA)
	gtest_discover_tests(drivers_libcamera_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS drivers)
endif()

# The real libcamera (its UVC pipeline handler), libcamera_session.cpp (the module, loaded as the
# program loads it) and libcamera_camera.cpp over a fake USB camera: udev's enumerator, the media
# controller, the V4L2 node (libcamera's raw syscalls) and sysfs, exported from the executable.
if(RELICSCAN_WITH_LIBCAMERA)
	add_executable(drivers_libcamera_uvc_tests
		libcamera_uapi/libcamera_uvc_test.cpp
		libcamera_uapi/fake_uvc_uapi.cpp
		libcamera_uapi/uvc_shim.c)
	set_target_properties(drivers_libcamera_uvc_tests PROPERTIES ENABLE_EXPORTS ON)
	target_link_libraries(drivers_libcamera_uvc_tests PRIVATE relicscan::drivers relicscan_test_support ${CMAKE_DL_LIBS})
	add_dependencies(drivers_libcamera_uvc_tests relicscan_libcamera)
	gtest_discover_tests(drivers_libcamera_uvc_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS drivers)
endif()

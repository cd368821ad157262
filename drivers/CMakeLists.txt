# relicscan_drivers: hardware behind small interfaces (DESIGN.md "Drivers").
#   relicscan_drivers_common  the interfaces and the logic that touches no kernel (planning, patterns)
#   relicscan_drivers_<name>  one target per real driver, built when its library is found
#   relicscan_drivers         factory + mocks, linking all of the above: what others link
# GCC 12 warns -Wrestrict on "literal" + std::string at -O2 (GCC bug 105651, a false positive).
set(RELICSCAN_DRIVERS_WARNINGS $<$<AND:$<CXX_COMPILER_ID:GNU>,$<VERSION_LESS:$<CXX_COMPILER_VERSION>,13>>:-Wno-restrict>)

add_library(relicscan_drivers_common STATIC
	common/src/result.cpp
	common/src/clock.cpp
	common/src/device.cpp
	common/src/image.cpp
	common/src/turntable.cpp
	common/src/button.cpp
	common/src/status_led.cpp
	common/src/camera.cpp
	common/src/projector.cpp
	common/src/projector_latency.cpp
	common/src/settle_measure.cpp
	common/src/step_planner.cpp
	common/src/step_executor.cpp
	common/src/driver_clock.cpp
	common/src/button_debouncer.cpp)
target_include_directories(relicscan_drivers_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relicscan_drivers_common PUBLIC relicscan::core Threads::Threads)

# GPIO drivers' logic over the GpioChip seam: always built and tested; libgpiod only in gpiod_chip.cpp.
add_library(relicscan_drivers_gpio STATIC
	gpiod/src/gpio_turntable.cpp
	gpiod/src/gpio_button.cpp
	gpiod/src/gpio_status_led.cpp)
target_include_directories(relicscan_drivers_gpio PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/gpiod/include)
target_link_libraries(relicscan_drivers_gpio PUBLIC relicscan_drivers_common)

if(RELICSCAN_WITH_GPIOD)
	add_library(relicscan_drivers_gpiod STATIC gpiod/src/gpiod_chip.cpp gpiod/src/gpiod_backends.cpp)
	target_link_libraries(relicscan_drivers_gpiod PUBLIC relicscan_drivers_gpio PRIVATE PkgConfig::RELICSCAN_GPIOD)
endif()

# V4L2: kernel headers only (always built); the kernel calls go through V4l2Io.
find_package(JPEG REQUIRED)
add_library(relicscan_drivers_v4l2 STATIC
	v4l2/src/v4l2_io.cpp
	v4l2/src/v4l2_format.cpp
	v4l2/src/v4l2_probe.cpp
	v4l2/src/pixel_convert.cpp
	v4l2/src/mjpeg_decoder.cpp
	v4l2/src/v4l2_camera.cpp
	v4l2/src/v4l2_backends.cpp)
target_include_directories(relicscan_drivers_v4l2 PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/v4l2/include)
target_link_libraries(relicscan_drivers_v4l2 PUBLIC relicscan_drivers_common PRIVATE JPEG::JPEG)

# DRM/KMS: the projector's logic over DrmBackend (always built); libdrm only in drm_device.cpp.
add_library(relicscan_drivers_kms STATIC drm/src/drm_projector.cpp)
target_include_directories(relicscan_drivers_kms PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/drm/include)
target_link_libraries(relicscan_drivers_kms PUBLIC relicscan_drivers_common)
if(RELICSCAN_WITH_DRM)
	add_library(relicscan_drivers_drm STATIC drm/src/drm_device.cpp drm/src/drm_backends.cpp)
	target_link_libraries(relicscan_drivers_drm PUBLIC relicscan_drivers_kms PRIVATE PkgConfig::RELICSCAN_LIBDRM)
endif()

# libcamera: the camera's logic over LcBackend (always built), and the loader of the module that
# holds libcamera_session.cpp, the only file calling libcamera (loaded on first use: libcamera and
# its tracing library are not loaded by every command).
add_library(relicscan_drivers_lccam STATIC libcamera/src/libcamera_camera.cpp libcamera/src/libcamera_loader.cpp
	libcamera/src/libcamera_backends.cpp)
target_include_directories(relicscan_drivers_lccam PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/libcamera/include)
target_link_libraries(relicscan_drivers_lccam PUBLIC relicscan_drivers_common relicscan_drivers_v4l2)
if(RELICSCAN_WITH_LIBCAMERA)
	add_library(relicscan_libcamera MODULE libcamera/src/libcamera_session.cpp libcamera/src/libcamera_controls.cpp
		libcamera/src/libcamera_plugin.cpp)
	target_include_directories(relicscan_libcamera PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libcamera/include)
	target_link_libraries(relicscan_libcamera PRIVATE relicscan_drivers_common PkgConfig::RELICSCAN_LIBCAMERA)
	relicscan_plugin(relicscan_libcamera)
endif()

add_library(relicscan_drivers STATIC
	src/factory.cpp
	mock/src/mock_faults.cpp
	mock/src/mock_turntable.cpp
	mock/src/mock_button.cpp
	mock/src/mock_status_led.cpp
	mock/src/mock_camera.cpp
	mock/src/mock_projector.cpp
	mock/src/mock_backends.cpp
	inventory/src/inventory.cpp)
add_library(relicscan::drivers ALIAS relicscan_drivers)
target_include_directories(relicscan_drivers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/mock/include
	${CMAKE_CURRENT_SOURCE_DIR}/inventory/include)
target_link_libraries(relicscan_drivers PUBLIC relicscan_drivers_common)
target_link_libraries(relicscan_drivers PUBLIC relicscan_drivers_gpio relicscan_drivers_v4l2 relicscan_drivers_kms relicscan_drivers_lccam)
target_compile_definitions(relicscan_drivers PUBLIC RELICSCAN_HAVE_V4L2)
if(RELICSCAN_WITH_GPIOD)
	target_link_libraries(relicscan_drivers PUBLIC relicscan_drivers_gpiod)
	target_compile_definitions(relicscan_drivers PUBLIC RELICSCAN_HAVE_GPIOD)
endif()

foreach(_t relicscan_drivers_common relicscan_drivers_gpio relicscan_drivers_v4l2 relicscan_drivers_kms relicscan_drivers_lccam relicscan_drivers)
	target_compile_options(${_t} PRIVATE ${RELICSCAN_DRIVERS_WARNINGS})
endforeach()
if(RELICSCAN_WITH_GPIOD)
	target_compile_options(relicscan_drivers_gpiod PRIVATE ${RELICSCAN_DRIVERS_WARNINGS})
endif()
if(RELICSCAN_WITH_LIBCAMERA)
	add_dependencies(relicscan_drivers relicscan_libcamera)
	target_compile_definitions(relicscan_drivers PUBLIC RELICSCAN_HAVE_LIBCAMERA)
	target_compile_options(relicscan_libcamera PRIVATE ${RELICSCAN_DRIVERS_WARNINGS})
endif()
if(RELICSCAN_WITH_DRM)
	target_link_libraries(relicscan_drivers PUBLIC relicscan_drivers_drm)
	target_compile_definitions(relicscan_drivers PUBLIC RELICSCAN_HAVE_DRM)
	target_compile_options(relicscan_drivers_drm PRIVATE ${RELICSCAN_DRIVERS_WARNINGS})
endif()

# The virtual scan rig.
add_subdirectory(sim)

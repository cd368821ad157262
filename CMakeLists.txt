cmake_minimum_required(VERSION 3.25)
project(relicscan VERSION 0.1.0 DESCRIPTION "Field scan station for archaeology" LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
	set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
	set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
	set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(RELICSCAN_BUILD_TESTS "Build the GoogleTest suites" ON)
option(RELICSCAN_BUILD_BENCH "Build relicscan_bench" ON)
option(RELICSCAN_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

add_compile_options(-Wall -Wextra)
# Static libraries also go into the modules (librelicscan_*.so, see core/common plugin.h).
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(RELICSCAN_PLUGIN_BUILD_DIR ${CMAKE_BINARY_DIR}/lib/relicscan)
# A module: built into the build tree's lib/relicscan (where the executables find it) and
# installed to lib/relicscan next to bin/.
function(relicscan_plugin target)
	set_target_properties(${target} PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${RELICSCAN_PLUGIN_BUILD_DIR}
		CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
	# The static libraries inside stay private to the module (only its entry points are exported).
	target_link_options(${target} PRIVATE -Wl,--exclude-libs,ALL)
	install(TARGETS ${target} LIBRARY DESTINATION lib/relicscan)
endfunction()
# Only the libraries a binary really calls are loaded at start-up (PCL and OpenCV bring many).
add_link_options(-Wl,--as-needed)
if(RELICSCAN_SANITIZE)
	add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
	add_link_options(-fsanitize=address,undefined)
endif()

# Dependencies: Debian 12 packages only (see scripts/setup-debian.sh).
find_package(Threads REQUIRED)
find_package(PNG REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs calib3d structured_light)
find_package(PCL 1.13 REQUIRED COMPONENTS common io filters search kdtree features registration)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
# libdeflate: the PNG streams' Adler-32 (ten times zlib's; a libtiff-dev dependency of OpenCV too).
pkg_check_modules(RELICSCAN_LIBDEFLATE REQUIRED IMPORTED_TARGET libdeflate)

include(cmake/PclTarget.cmake)

add_subdirectory(core)
include(drivers/options.cmake)
add_subdirectory(drivers)
add_subdirectory(station)

if(RELICSCAN_BUILD_TESTS)
	find_package(GTest REQUIRED)
	enable_testing()
	add_subdirectory(tests)
endif()
if(RELICSCAN_BUILD_BENCH)
	find_package(benchmark REQUIRED)
	add_subdirectory(bench)
endif()

include(cmake/Packaging.cmake)

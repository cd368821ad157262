# relicscan_bench: Google Benchmark programs for the hot paths (built by the default build).
add_executable(relicscan_bench
	bench_unfold.cpp
	bench_sherd.cpp
	bench_decode.cpp
	bench_reconstruct.cpp
	cylinder_baseline.cpp)
target_link_libraries(relicscan_bench PRIVATE relicscan::core relicscan::sim benchmark::benchmark
	${OpenCV_LIBS})
# png_deflate.h is the unfolding's own header (BM_PngDeflate), libdeflate its comparison.
target_include_directories(relicscan_bench PRIVATE ${CMAKE_SOURCE_DIR}/tests/support ${CMAKE_SOURCE_DIR}/core/unfold/src)
target_link_libraries(relicscan_bench PRIVATE PkgConfig::RELICSCAN_LIBDEFLATE)
target_include_directories(relicscan_bench SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

# The cylinder unroll as a process of its own (the reference of the unfold process's target).
add_executable(relicscan_cylinder_baseline cylinder_baseline_main.cpp cylinder_baseline.cpp)
target_link_libraries(relicscan_cylinder_baseline PRIVATE relicscan::core)

# BM_Preview: the daemon's preview through its HTTP server on loopback (the station library).
pkg_check_modules(RELICSCAN_HTTPLIB_BENCH REQUIRED IMPORTED_TARGET cpp-httplib)
add_executable(relicscan_station_bench bench_daemon.cpp)
target_include_directories(relicscan_station_bench PRIVATE ${CMAKE_SOURCE_DIR}/tests/support ${CMAKE_SOURCE_DIR}/station/src)
target_link_libraries(relicscan_station_bench PRIVATE relicscan::station benchmark::benchmark
	PkgConfig::RELICSCAN_HTTPLIB_BENCH)

# The synthetic relics of the unfolding's output checks (docs/performance.md, evidence).
add_executable(relicscan_write_cases write_cases.cpp)
target_link_libraries(relicscan_write_cases PRIVATE relicscan::core)
# Designated initialisers with defaulted members, as in the tests.
target_compile_options(relicscan_write_cases PRIVATE -Wno-missing-field-initializers)

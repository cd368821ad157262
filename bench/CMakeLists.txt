# relicscan_bench: Google Benchmark programs for the hot paths (built by the default build).
add_executable(relicscan_bench
	bench_decode.cpp)
target_link_libraries(relicscan_bench PRIVATE benchmark::benchmark benchmark::benchmark_main relicscan::core relicscan::sim
	${OpenCV_LIBS})
target_include_directories(relicscan_bench SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

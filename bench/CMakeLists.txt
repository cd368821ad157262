# relicscan_bench: Google Benchmark programs for the hot paths (built by the default build).

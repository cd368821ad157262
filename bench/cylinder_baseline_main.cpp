/* relicscan_cylinder_baseline IN.ply OUT.png: the plain cylinder unroll as a process of its own,
 * to time against the `relicscan unfold` process (issue 2's target: at most twice this). It reads
 * with relicscan's reader and writes with relicscan's PNG writer (OpenCV's imgcodecs would add
 * 130 ms of library loading to the reference and flatter the comparison). */
#include <cstdio>

#include "cylinder_baseline.h"
#include "relicscan/cloud/cloud_io.h"
#include "relicscan/common/heap.h"

int main(int argc, char **argv)
{
	using namespace relicscan;
	if (argc != 3) {
		std::fprintf(stderr, "usage: relicscan_cylinder_baseline IN.ply OUT.png\n");
		return 2;
	}
	tuneHeapForLargeBuffers();
	auto input = cloud::readCloud(argv[1]);
	if (!input.status.ok()) {
		std::fprintf(stderr, "relicscan_cylinder_baseline: %s\n", input.status.message().c_str());
		return input.status.exitCode();
	}
	const unfold::Image img = bench::cylinderUnroll(input.cloud);
	if (Status s = unfold::writePng(argv[2], img, 0.0); !s.ok()) {
		std::fprintf(stderr, "relicscan_cylinder_baseline: %s\n", s.message().c_str());
		return s.exitCode();
	}
	return 0;
}

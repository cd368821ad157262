/* The 24-view scans of the dark amphora (the pair 39 s - 2 min on the shared machine): label
 * "long", left out of the test workflow; `ctest --test-dir build/release -L long`. */
#include "capture_scan.h"

using namespace relicscan;
using namespace relicscan::test;

TEST(CaptureLong, DarkAmphora24Views)
{
	const CaptureCase old = scanAmphora(
	    "albedo_scale = 0.16\n", 24, Exposure::Nominal, sl::HdrMode::Off, "dark-nominal-24");
	const CaptureCase now = scanAmphora(
	    "albedo_scale = 0.16\n", 24, Exposure::Metered, sl::HdrMode::Auto, "dark-24");
	EXPECT_GE(now.accuracy.coverage, 0.97);
	EXPECT_LE(now.accuracy.rms, 0.05);
	EXPECT_LT(old.accuracy.coverage, 0.97);
}

/* The 24-view scans of the dark amphora (the pair 39 s - 2 min on the shared machine) and of
 * the decorated light amphora (about 1 min): label
 * "long", left out of the test workflow; `ctest --test-dir build/release -L long`. */
#include "capture_scan.h"
#include "decorated_amphora.h"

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

/* The decorated light amphora with 24 views (decorated_amphora.h). fd8c425 on the same scene and
 * calibration: 0.0114 mm RMS, p99 0.041 mm, 100.00 %, relief correlation 0.382 (D) and 0.700
 * (smooth); main's default capture 0.0107 mm, 0.041 mm, 100.00 %, 0.382 and 0.727. Bounds as in
 * SimCapture.DecoratedLightAmphoraKeepsItsFigures: 10 % on the distances, half a point of
 * coverage, 0.02 of correlation. */
TEST(CaptureLong, DecoratedLightAmphora24Views)
{
	const DecoratedScan now = scanDecoratedAmphora(24, "decorated-24");
	ASSERT_TRUE(now.ok);
	EXPECT_GE(now.figures.accuracy.coverage, 0.995);
	EXPECT_LE(now.figures.accuracy.rms, 0.0125);
	EXPECT_LE(now.figures.accuracy.p99, 0.045);
	EXPECT_GE(now.figures.patchCorrelation, 0.36);
	EXPECT_GE(now.figures.smoothCorrelation, 0.68);
}

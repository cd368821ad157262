#include <cmath>

#include <gtest/gtest.h>

#include "distortion.h"
#include "unfold_geometry.h"

using namespace relicscan::unfold;

using relicscan::unfold::test::revolutionGrid;

TEST(Distortion, ThePapersMapKeepsRowsAndShearsAConesMeridians)
{
	/* A cone r = 60 - 0.25 z, rows 10 mm apart, 24 columns. Developed, row i is a straight line
	 * of chords c_i = 2 r_i sin(pi / c) at height y_i: a cell's row mid-line keeps its length
	 * (1), and its meridian mid-line runs from ((j + 1/2) c_i, y_i) to ((j + 1/2) c_(i+1),
	 * y_(i+1)), so its stretch is sqrt(((j + 1/2) dc)^2 + s^2) / sqrt((dr cos(pi / c))^2 +
	 * dz^2), s the slant (j + 1/2 counted from the meridian on either side of the seam). */
	const int rows = 6, cols = 24;
	const double h = 10.0;
	auto radius = [](double z) { return 60.0 - 0.25 * z; };
	const auto P = revolutionGrid(rows, cols, h, radius);
	const PeerDevelopment peers = fitPeers(P, rows, cols, 0.0, Method::Paper);
	const GridDevelopment g = developGrid(P, rows, cols, peers);
	const DistortionResult d
	    = measureDistortion(buildPatches(P, rows, cols), g, peers, rows, cols);
	ASSERT_EQ(d.cells.size(), static_cast<size_t>(rows * cols));
	const double dr = radius(h) - radius(0.0), s = std::hypot(dr, h),
		     dc = 2.0 * dr * std::sin(M_PI / cols);
	double maxMer = 0.0;
	for (int i = 0; i < rows; i++)
		for (int j = 0; j < cols; j++) {
			const CellDistortion &c = d.cells[i * cols + j];
			EXPECT_NEAR(c.rowStretch, 1.0, 1e-6);
			const double k = j < g.seam ? j + 0.5 : cols - j - 0.5;
			const double want
			    = std::hypot(k * dc, s) / std::hypot(dr * std::cos(M_PI / cols), h);
			EXPECT_NEAR(c.meridianStretch, want, 1e-6) << i << " " << j;
			maxMer = std::max(maxMer, want);
		}
	EXPECT_NEAR(d.summary.rowMax, 1.0, 1e-6);
	EXPECT_NEAR(d.summary.meridianMax, maxMer, 1e-6);
	EXPECT_LT(d.summary.rowRms, 1e-6);
}

TEST(Distortion, TheCylinderPeerStretchesTheChordsToTheirArcs)
{
	/* The cylinder peer on a cylinder of radius 50 mm: x = R phi along the rows, so a row's
	 * mid-line (a chord 2 R sin(pi / c) on the patch) develops to its arc 2 pi R / c: stretch
	 * (pi / c) / sin(pi / c); the meridians are straight and keep their length (1). */
	const int rows = 4, cols = 12;
	const auto P = revolutionGrid(rows, cols, 10.0, [](double) { return 50.0; });
	const PeerDevelopment peers = fitPeers(P, rows, cols, 0.0, Method::Cylinder);
	const GridDevelopment g = developGrid(P, rows, cols, peers);
	const DistortionResult d
	    = measureDistortion(buildPatches(P, rows, cols), g, peers, rows, cols);
	const double want = (M_PI / cols) / std::sin(M_PI / cols);
	for (const CellDistortion &c : d.cells) {
		EXPECT_NEAR(c.rowStretch, want, 1e-6);
		EXPECT_NEAR(c.meridianStretch, 1.0, 1e-6);
	}
	EXPECT_NEAR(d.summary.rowRms, want - 1.0, 1e-6);
}

TEST(Distortion, AMismatchedGridGivesNoCells)
{
	const auto P = revolutionGrid(2, 6, 10.0, [](double) { return 20.0; });
	const PeerDevelopment peers = fitPeers(P, 2, 6, 0.0, Method::Paper);
	const GridDevelopment g = developGrid(P, 2, 6, peers);
	EXPECT_TRUE(measureDistortion(buildPatches(P, 2, 6), g, peers, 3, 6).cells.empty());
}

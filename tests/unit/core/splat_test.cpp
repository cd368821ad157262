#include <cmath>

#include <gtest/gtest.h>

#include "splat.h"

using namespace relicscan;
using namespace relicscan::unfold;

namespace
{

/* Kept points at the centres of a 0.5 mm grid over x in [0, 10), y in [0, 8) (one a pixel at
 * S = 0.5, spacing 0.5: no footprint), relief x + 2 y, colour from (x, y), cell = its column
 * (4 mm wide), the point at (5.25, 4.25) left out (a one-pixel hole), a far point not kept. */
struct Grid {
	UnfoldResult u;
	cloud::PointCloud cloud;
	Grid()
	{
		for (int i = 0; i < 16; i++)
			for (int j = 0; j < 20; j++) {
				const float x = 0.25f + 0.5f * j, y = 0.25f + 0.5f * i;
				const bool hole = i == 8 && j == 10;
				add(x, y, x + 2 * y, !hole, static_cast<int32_t>(x / 4.0f));
			}
		add(100.0f, 100.0f, 9.0f, false, 0);
		u.pointSpacingMm = 0.5;
	}
	void add(float x, float y, float rel, bool kept, int32_t cell)
	{
		u.x.push_back(x);
		u.y.push_back(y);
		u.relief.push_back(rel);
		u.d.push_back(-rel);
		u.kept.push_back(kept);
		u.cell.push_back(cell);
		cloud.points.emplace_back(0.0f, 0.0f, 0.0f);
		cloud.colors.push_back(
		    {static_cast<uint8_t>(10 * x), static_cast<uint8_t>(20 * y), 7});
	}
};

} // namespace

TEST(Splat, EachPointToItsPixelAndAHoleClosedFromItsNeighbours)
{
	/* The image spans the kept points (20 x 16 px, the top-left corner at x 0.25, y 7.75 less
	 * half a pixel's rounding: x0 = xmin, y0 = ymax); each pixel holds its point's relief and
	 * colour exactly; the hole is closed from the 5 x 5 box about it, which on a linear relief
	 * (1 mm a pixel down, 0.5 across) is its own value to 0.02 mm; the patch's D is drawn when
	 * asked. */
	Grid g;
	SplatOptions o;
	o.mmPerPx = 0.5;
	const Splat s = splatPoints(g.cloud, g.u, o);
	ASSERT_TRUE(s.status.ok()) << s.status.message();
	EXPECT_EQ(s.width, 20);
	EXPECT_EQ(s.height, 16);
	EXPECT_NEAR(s.x0, 0.25, 1e-6);
	EXPECT_NEAR(s.y0, 7.75, 1e-6);
	EXPECT_TRUE(s.colour);
	EXPECT_EQ(s.reliefSource, ReliefSource::Smooth);
	double worst = 0.0;
	size_t undrawn = 0, wrongColour = 0, wrongCell = 0;
	for (int r = 0; r < s.height; r++)
		for (int c = 0; c < s.width; c++) {
			const size_t p = static_cast<size_t>(r) * s.width + c;
			const double x = s.x0 + c * 0.5,
				     y = s.y0 - r * 0.5; // the point at this pixel
			undrawn += s.drawn[p] == 0;
			if (r == 7 && c == 10)
				EXPECT_NEAR(s.relief[p], x + 2 * y, 0.02)
				    << "the closed hole (its box's weights favour the median)";
			else
				worst = std::max(worst, std::abs(s.relief[p] - (x + 2 * y)));
			const uint8_t *px = s.colourImage.data.data() + 3 * p;
			if (!(r == 7 && c == 10))
				wrongColour += px[0] != static_cast<uint8_t>(10 * x)
				    || px[1] != static_cast<uint8_t>(20 * y) || px[2] != 7;
			wrongCell += s.cells[p] != static_cast<int32_t>(x / 4.0);
		}
	EXPECT_EQ(undrawn, 0u);
	EXPECT_LT(worst, 1e-5) << "mm: the relief per pixel";
	EXPECT_EQ(wrongColour, 0u);
	EXPECT_EQ(wrongCell, 0u);
	o.reliefSource = ReliefSource::Patch;
	const Splat patch = splatPoints(g.cloud, g.u, o);
	EXPECT_EQ(patch.reliefSource, ReliefSource::Patch);
	EXPECT_NEAR(patch.relief[0], -(0.25 + 2 * 7.75), 1e-5);
}

TEST(Splat, NothingKeptOrTooLargeIsRefused)
{
	Grid g;
	SplatOptions o;
	o.mmPerPx = 0.5;
	std::fill(g.u.kept.begin(), g.u.kept.end(), uint8_t(0));
	EXPECT_EQ(splatPoints(g.cloud, g.u, o).status.code(), StatusCode::TooFewPoints);
	Grid big;
	o.mmPerPx = 1e-4;
	const Splat s = splatPoints(big.cloud, big.u, o);
	EXPECT_EQ(s.status.code(), StatusCode::InvalidArgument);
	EXPECT_NE(s.status.message().find("choose a larger pixel size"), std::string::npos);
}

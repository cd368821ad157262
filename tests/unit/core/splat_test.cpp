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
struct Points {
	UnfoldResult u;
	cloud::PointCloud cloud;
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

struct Grid : Points {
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

TEST(Splat, AFootprintFillsBetweenSparsePointsWithAndWithoutColour)
{
	/* Points 1 mm apart drawn at 0.5 mm a pixel: a footprint of 1 px (0.9 x spacing / S), so a
	 * pixel between points is drawn from 0.15 of the 5 x 5 box about it. On a gentle linear
	 * relief (0.001 x + 0.002 y mm) and a linear colour (10 x, 20 y per mm), every pixel at
	 * least 2 px inside the grid is drawn and holds the truth at its centre: the relief within
	 * 1 um, the colour within 1 level. The image is 39 px wide: two blocks of 16 pixels drawn
	 * together and 7 drawn one by one. Without colour the relief is bit for bit the same. */
	Points g;
	for (int i = 0; i < 12; i++)
		for (int j = 0; j < 20; j++) {
			const float x = 0.5f + j, y = 0.5f + i;
			g.add(x, y, 0.001f * x + 0.002f * y, true, j / 4);
		}
	g.u.pointSpacingMm = 1.0;
	SplatOptions o;
	o.mmPerPx = 0.5;
	const Splat s = splatPoints(g.cloud, g.u, o);
	ASSERT_TRUE(s.status.ok()) << s.status.message();
	ASSERT_EQ(s.width, 39);
	ASSERT_EQ(s.height, 23);
	ASSERT_TRUE(s.colour);
	double worstRelief = 0.0;
	int worstColour = 0;
	size_t undrawn = 0, inside = 0;
	for (int r = 2; r < s.height - 2; r++)
		for (int c = 2; c < s.width - 2; c++) {
			const size_t p = static_cast<size_t>(r) * s.width + c;
			const double x = s.x0 + c * 0.5, y = s.y0 - r * 0.5;
			inside++;
			undrawn += s.drawn[p] == 0;
			worstRelief = std::max(
			    worstRelief, std::abs(s.relief[p] - (0.001 * x + 0.002 * y)));
			const uint8_t *px = s.colourImage.data.data() + 3 * p;
			worstColour = std::max(
			    {worstColour, std::abs(px[0] - static_cast<int>(std::lround(10 * x))),
				std::abs(px[1] - static_cast<int>(std::lround(20 * y))),
				std::abs(px[2] - 7)});
		}
	EXPECT_EQ(inside, 35u * 19u);
	EXPECT_EQ(undrawn, 0u);
	EXPECT_LT(worstRelief, 1e-3) << "mm";
	EXPECT_LE(worstColour, 1) << "levels";

	g.cloud.colors.clear();
	const Splat grey = splatPoints(g.cloud, g.u, o);
	ASSERT_TRUE(grey.status.ok()) << grey.status.message();
	EXPECT_FALSE(grey.colour);
	const size_t npx = static_cast<size_t>(s.width) * s.height;
	size_t differ = 0;
	for (size_t p = 0; p < npx; p++)
		differ += grey.relief[p] != s.relief[p] || grey.drawn[p] != s.drawn[p];
	EXPECT_EQ(differ, 0u);

	/* A pattern of period 2 mm across (4 px: the relief +-0.05 mm and the red 40 or 200 from
	 * point to point): a pixel's value depends on the points within 2 px only, so columns 16
	 * apart, one drawn in a block and one alone, hold the same floats and bytes. */
	for (size_t k = 0; k < g.u.x.size(); k++) {
		const bool odd = static_cast<int>(g.u.x[k]) % 2 == 1;
		g.u.relief[k] = 0.002f * g.u.y[k] + (odd ? 0.05f : -0.05f);
		g.cloud.colors.push_back({static_cast<uint8_t>(odd ? 200 : 40), 90, 7});
	}
	const Splat periodic = splatPoints(g.cloud, g.u, o);
	ASSERT_TRUE(periodic.status.ok()) << periodic.status.message();
	size_t unlike = 0, compared = 0;
	for (int r = 0; r < periodic.height; r++)
		for (int c = 16; c + 16 < periodic.width - 2; c++) {
			const size_t p = static_cast<size_t>(r) * periodic.width + c, q = p + 16;
			const uint8_t *a = periodic.colourImage.data.data() + 3 * p,
				      *b = a + 3 * 16;
			unlike += periodic.relief[p] != periodic.relief[q]
			    || periodic.drawn[p] != periodic.drawn[q] || a[0] != b[0]
			    || a[1] != b[1] || a[2] != b[2];
			compared++;
		}
	EXPECT_EQ(compared, 23u * 5u) << "columns 16-20 against 32-36";
	EXPECT_EQ(unlike, 0u);
	const size_t mid = 11 * periodic.width + 18; // between two points: a blend of both
	EXPECT_GT(periodic.colourImage.data[3 * mid], 40);
	EXPECT_LT(periodic.colourImage.data[3 * mid], 200);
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

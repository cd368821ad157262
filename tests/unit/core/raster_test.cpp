/* The rasteriser against what a plain cylinder must look like. */
#include <cmath>

#include <gtest/gtest.h>

#include "relicscan/unfold/raster.h"
#include "relicscan/unfold/unfold.h"
#include "synthetic_relic.h"

using namespace relicscan;
using namespace relicscan::unfold;

namespace
{

constexpr double kRadius = 40.0, kHeight = 100.0;

/* A cylinder of one colour, randomly sampled (so small holes occur), optionally with a gap of
 * gapDeg degrees around theta = 90 degrees. */
test::SyntheticRelic cylinder(double gapDeg = 0.0)
{
	test::RelicSpec spec;
	spec.radius = [](double) { return kRadius; };
	spec.heightMm = kHeight;
	spec.points = 500000;
	spec.colour = true;
	spec.colourAt = [](double, double) { return cloud::Rgb {200, 100, 50}; };
	test::SyntheticRelic relic = test::makeRelic(spec);
	if (gapDeg > 0) {
		test::SyntheticRelic kept;
		for (size_t k = 0; k < relic.cloud.size(); k++) {
			if (std::abs(std::remainder(relic.theta[k] - M_PI / 2, 2 * M_PI))
			    < gapDeg * M_PI / 360)
				continue;
			kept.cloud.points.push_back(relic.cloud.points[k]);
			kept.cloud.colors.push_back(relic.cloud.colors[k]);
		}
		return kept;
	}
	return relic;
}

struct Rendered {
	UnfoldResult unfolding;
	RasterResult raster;
};

Rendered render(const cloud::PointCloud &cloud)
{
	UnfoldOptions o;
	o.axis.mode = AxisMode::GivenZ;
	Rendered r;
	r.unfolding = unfoldCloud(cloud, o);
	EXPECT_TRUE(r.unfolding.status.ok()) << r.unfolding.status.message();
	r.raster = renderImages(cloud, r.unfolding);
	EXPECT_TRUE(r.raster.status.ok()) << r.raster.status.message();
	return r;
}

/* The pixel column and row of a developed point. */
int colOf(const RasterResult &ra, double x)
{
	return static_cast<int>(std::floor((x - ra.x0) / ra.mmPerPx));
}
int rowOf(const RasterResult &ra, double y)
{
	return static_cast<int>(std::floor((ra.y0 - y) / ra.mmPerPx));
}

bool white(const Image &img, int c, int r)
{
	const uint8_t *p = img.pixel(c, r);
	return p[0] == 255 && p[1] == 255 && p[2] == 255;
}

} // namespace

TEST(Raster, UniformCylinderIsOneColourWithoutHolesOrStreaks)
{
	const auto relic = cylinder();
	const Rendered r = render(relic.cloud);
	const RasterResult &ra = r.raster;
	const Image &img = ra.unfolded;
	ASSERT_FALSE(img.empty());
	/* The developed rectangle: x in (-pi R, pi R), y in (0, H). */
	const int c0 = colOf(ra, -M_PI * kRadius), c1 = colOf(ra, M_PI * kRadius);
	const int r0 = rowOf(ra, kHeight), r1 = rowOf(ra, 0.0);
	const int m = 3; // edge pixels: partly covered
	size_t inside = 0, wrong = 0, holes = 0, outsideDrawn = 0;
	for (int y = 0; y < img.height; y++)
		for (int x = 0; x < img.width; x++) {
			const bool in = x > c0 + m && x < c1 - m && y > r0 + m && y < r1 - m;
			const bool out = x < c0 - m || x > c1 + m || y < r0 - m || y > r1 + m;
			const uint8_t *p = img.pixel(x, y);
			if (in) {
				inside++;
				if (white(img, x, y))
					holes++;
				else if (std::abs(p[0] - 200) > 1 || std::abs(p[1] - 100) > 1
				    || std::abs(p[2] - 50) > 1)
					wrong++;
			} else if (out && !white(img, x, y)) {
				outsideDrawn++;
			}
		}
	std::printf("%d x %d px, %zu inside: %zu holes, %zu off-colour; %zu drawn outside\n",
	    img.width, img.height, inside, holes, wrong, outsideDrawn);
	ASSERT_GT(inside, 1000000u);
	/* Random sampling leaves a few gaps wider than the footprint and the 2 px hole fill. */
	EXPECT_LT(static_cast<double>(holes), 1e-4 * static_cast<double>(inside))
	    << "small holes are filled";
	EXPECT_EQ(wrong, 0u) << "every drawn pixel has the cylinder's colour (within 1 level)";
	EXPECT_EQ(outsideDrawn, 0u) << "nothing drawn off the surface";
}

TEST(Raster, RealGapStaysEmpty)
{
	/* A 4 degree gap (2.8 mm, about 20 px at the default pixel size) around 90 degrees. */
	const auto relic = cylinder(4.0);
	const Rendered r = render(relic.cloud);
	const RasterResult &ra = r.raster;
	const double xGap = kRadius * M_PI / 2, half = kRadius * 2.0 * M_PI / 180.0;
	/* A point's footprint (about its spacing) and the hole fill (2 px) reach into the gap. */
	const int reach = static_cast<int>(std::ceil(r.unfolding.pointSpacingMm / ra.mmPerPx)) + 2;
	const int cg0 = colOf(ra, xGap - half) + reach, cg1 = colOf(ra, xGap + half) - reach;
	ASSERT_GT(cg1 - cg0, 8);
	size_t drawn = 0, total = 0;
	for (int y = rowOf(ra, kHeight - 5); y < rowOf(ra, 5); y++)
		for (int x = cg0; x <= cg1; x++, total++)
			drawn += !white(ra.unfolded, x, y);
	std::printf("gap: %zu of %zu pixels drawn\n", drawn, total);
	EXPECT_EQ(drawn, 0u);
	/* And the relief16 image marks the gap as no data (0). */
	const auto *d16 = reinterpret_cast<const uint16_t *>(ra.relief16.data.data());
	EXPECT_EQ(d16[static_cast<size_t>(rowOf(ra, kHeight / 2)) * ra.width + (cg0 + cg1) / 2], 0);
}

TEST(Raster, ReliefPngAndTheGreyUnfoldedAreTheScaleShadedByTheSlope)
{
	/* A development without colour straight to renderImages: a point at each pixel's centre
	 * (0.25 mm, 165 x 40 px, so no footprint and no hole) on the plane D = 0.1 (x - 20.625)
	 * + 0.05 (y - 5) mm, -2.3 to +2.3 mm. Its hill shading is the same at every pixel off the
	 * image's edges: light (-1, -1, 1.4142) normalised, normal (-3 x 0.1, +3 x 0.05, 1)
	 * normalised (the image's rows run down y), in 1/255 steps. relief.png is the diverging
	 * scale (blue 33,102,172 - white 247 - red 178,24,43) at D over the scale metadata states,
	 * times 0.45 + 0.55 shade; the grey unfolded.png is 40 + 215 shade. Computed here in
	 * double, every pixel within 1 level; 165 columns are ten blocks of 16 drawn together and
	 * the rest one by one. */
	const double S = 0.25, slope = 0.1, slopeY = 0.05;
	const int w = 165, h = 40;
	UnfoldResult u;
	cloud::PointCloud cloud;
	for (int i = 0; i < h; i++)
		for (int j = 0; j < w; j++) {
			const float x = static_cast<float>(S * j + S / 2),
				    y = static_cast<float>(S * i + S / 2);
			const float d
			    = static_cast<float>(slope * (x - 20.625) + slopeY * (y - 5.0));
			u.x.push_back(x);
			u.y.push_back(y);
			u.relief.push_back(d);
			u.d.push_back(d);
			u.kept.push_back(1);
			u.cell.push_back(0);
			cloud.points.emplace_back(0.0f, 0.0f, 0.0f);
		}
	u.pointSpacingMm = S;
	u.maxAbsRelief = u.maxAbsD = slope * 20.625 + slopeY * 5.0;
	RasterOptions o;
	o.mmPerPx = S;
	o.sections = o.distortion = o.base = false;
	const RasterResult ra = renderImages(cloud, u, o);
	ASSERT_TRUE(ra.status.ok()) << ra.status.message();
	ASSERT_EQ(ra.width, w);
	ASSERT_EQ(ra.height, h);
	ASSERT_GT(ra.reliefScaleMm, 1.0);
	const double L = std::sqrt(1.0 + 1.0 + 1.4142 * 1.4142), nx = -3.0 * slope,
		     ny = 3.0 * slopeY;
	const double shade = std::round(255.0 * (nx * (-1.0 / L) + ny * (-1.0 / L) + 1.4142 / L)
				 / std::sqrt(nx * nx + ny * ny + 1.0))
	    / 255.0;
	const double white = 247, blue[3] = {33, 102, 172}, red[3] = {178, 24, 43};
	int worstRelief = 0, worstGrey = 0;
	size_t checked = 0, negative = 0;
	for (int r = 1; r < h - 1; r++)
		for (int c = 1; c < w - 1; c++) {
			const double d
			    = slope * (ra.x0 + S * c - 20.625) + slopeY * (ra.y0 - S * r - 5.0);
			const double t = std::clamp(d / ra.reliefScaleMm, -1.0, 1.0);
			negative += t < 0;
			const uint8_t *px = ra.relief.pixel(c, r), *grey = ra.unfolded.pixel(c, r);
			for (int k = 0; k < 3; k++) {
				const double ramp = t < 0 ? white + -t * (blue[k] - white)
							  : white + t * (red[k] - white);
				worstRelief = std::max(worstRelief,
				    std::abs(px[k]
					- static_cast<int>(
					    std::lround(ramp * (0.45 + 0.55 * shade)))));
				worstGrey = std::max(worstGrey,
				    std::abs(
					grey[k] - static_cast<int>(std::lround(40 + 215 * shade))));
			}
			checked++;
		}
	EXPECT_EQ(checked, static_cast<size_t>(h - 2) * (w - 2));
	EXPECT_GT(negative, checked / 3) << "both halves of the scale";
	EXPECT_LE(worstRelief, 1) << "levels";
	EXPECT_LE(worstGrey, 1) << "levels";

	/* relief16.png at every pixel, edges included: 32768 + D / mm_per_unit, within a unit (D
	 * here in double, there in float). */
	ASSERT_GT(ra.relief16MmPerUnit, 0.0);
	const auto *units = reinterpret_cast<const uint16_t *>(ra.relief16.data.data());
	double worstUnits = 0.0;
	for (int r = 0; r < h; r++)
		for (int c = 0; c < w; c++) {
			const double d
			    = slope * (ra.x0 + S * c - 20.625) + slopeY * (ra.y0 - S * r - 5.0);
			worstUnits = std::max(worstUnits,
			    std::abs(units[static_cast<size_t>(r) * w + c]
				- (ra.relief16Zero + d / ra.relief16MmPerUnit)));
		}
	EXPECT_LE(worstUnits, 1.0) << "units of " << ra.relief16MmPerUnit << " mm";
}

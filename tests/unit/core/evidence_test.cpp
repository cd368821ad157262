#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "relicscan/unfold/unfold.h"
#include "relicscan/unfold/unfold_outputs.h"
#include "synthetic_relic.h"

/* What relicscan's images must not show: features that are not on the relic (issue 23). */

using namespace relicscan;
using namespace relicscan::unfold;
using relicscan::test::makeRelic;

namespace
{

double p99(std::vector<double> v)
{
	if (v.empty())
		return 0.0;
	const size_t k = std::min(v.size() - 1, static_cast<size_t>(0.99 * v.size()));
	std::nth_element(v.begin(), v.begin() + k, v.end());
	return v[k];
}

struct FootFigures {
	double footP99 = 0.0, wallP99 = 0.0; // |relief| of the developed wall points, mm
	size_t foot = 0, wall = 0;
};

/* |relief| (truth 0: a plain relic) of the wall's developed points within 6 mm of the foot and
 * over the whole wall. */
FootFigures footFigures(const cloud::SyntheticRelic &relic, const UnfoldResult &r)
{
	std::vector<double> foot, wall;
	for (size_t k = 0; k < relic.z.size(); k++) {
		if (relic.part[k] != static_cast<uint8_t>(cloud::RelicPart::Wall) || r.part[k] != 0)
			continue;
		const double a = std::abs(r.relief[k] - relic.relief[k]);
		wall.push_back(a);
		if (relic.z[k] < 6.0)
			foot.push_back(a);
	}
	return {p99(foot), p99(wall), foot.size(), wall.size()};
}

UnfoldResult unfoldDefault(const cloud::SyntheticRelic &relic)
{
	UnfoldOptions o;
	o.axis.mode = AxisMode::Auto;
	return unfoldCloud(relic.cloud, o);
}

} // namespace

TEST(Evidence, APlainBasedVesselHasNoBandAtItsFoot)
{
	/* Two plain vessels on flat bases (no decoration: the true relief is 0 everywhere), 0.02 mm
	 * of noise, the defaults: a beaker narrowing to its mouth and a round-bellied pot. Within
	 * 6 mm of the foot and over the whole wall, the p99 of |relief| is at most 0.1 mm (it was
	 * 1.07 mm at the foot of a jar: a false cordon). */
	const cloud::SyntheticRelic beaker
	    = makeRelic({.radius = [](double z) { return 45.0 - 0.12 * z; },
		.heightMm = 110.0,
		.points = 250000,
		.noiseMm = 0.02,
		.seed = 11,
		.baseRadiusMm = 45.0});
	const cloud::SyntheticRelic pot = makeRelic(
	    {.radius = [](double z) { return 38.0 + 14.0 * std::sin(z / 100.0 * M_PI * 0.9); },
		.heightMm = 100.0,
		.points = 250000,
		.noiseMm = 0.02,
		.seed = 12,
		.baseRadiusMm = 38.0});
	for (const auto *relic : {&beaker, &pot}) {
		const UnfoldResult r = unfoldDefault(*relic);
		ASSERT_TRUE(r.status.ok()) << r.status.message();
		const FootFigures f = footFigures(*relic, r);
		std::printf("foot p99 %.3f mm (%zu points), wall p99 %.3f mm (%zu points)\n",
		    f.footP99, f.foot, f.wallP99, f.wall);
		EXPECT_GT(f.foot, 5000u);
		EXPECT_LE(f.footP99, 0.1);
		EXPECT_LE(f.wallP99, 0.1);
	}
}

TEST(Evidence, BossesAndCordonsStayLoopHandlesGoOut)
{
	/* A jar (held out: not the vase the issue measured) with an applied boss 6 mm high and 10
	 * mm across at 40 degrees, an applied cordon 4 mm high over 50 degrees of arc at 200
	 * degrees, and two loop handles at 90 and 300 degrees. The boss and the cordon are
	 * decoration: at least 95 % of their points are developed (the boss lost 1,217 of 1,523
	 * before, a hole ringed by its flank). The handles leave the wall as a loop does: at least
	 * 90 % of their points stay out of the development. */
	auto radius = [](double z) { return 48.0 + 10.0 * std::sin(z / 130.0 * M_PI); };
	auto relief = [&](double theta, double z) {
		const double rb = radius(60.0);
		const double dx = rb * std::remainder(theta - 40.0 * M_PI / 180.0, 2.0 * M_PI),
			     dz = z - 60.0;
		const double q = (dx * dx + dz * dz) / 25.0;
		double h = q < 1.0 ? 6.0 * std::sqrt(1.0 - q) : 0.0;
		const double a = std::remainder(theta - 200.0 * M_PI / 180.0, 2.0 * M_PI);
		const double w = (z - 30.0) / 3.0;
		if (std::abs(a) < 25.0 * M_PI / 180.0 && std::abs(w) < 1.0)
			h = std::max(h, 4.0 * std::sqrt(1.0 - w * w));
		return h;
	};
	const cloud::SyntheticRelic jar = makeRelic({.radius = radius,
	    .heightMm = 130.0,
	    .points = 300000,
	    .relief = relief,
	    .noiseMm = 0.02,
	    .seed = 21,
	    .handleAnglesDeg = {90.0, 300.0},
	    .handleZMm = 85.0,
	    .handleSpanMm = 40.0,
	    .handleThicknessMm = 9.0});
	const UnfoldResult r = unfoldDefault(jar);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	size_t boss = 0, bossKept = 0, cordon = 0, cordonKept = 0, handle = 0, handleOut = 0;
	for (size_t k = 0; k < jar.z.size(); k++) {
		if (jar.part[k] == static_cast<uint8_t>(cloud::RelicPart::Handle)) {
			handle++;
			handleOut += r.part[k] != 0;
		} else if (jar.relief[k] > 0.5) {
			const bool isBoss = jar.z[k] > 45.0;
			(isBoss ? boss : cordon)++;
			(isBoss ? bossKept : cordonKept) += r.part[k] == 0;
		}
	}
	std::printf("boss %zu of %zu developed, cordon %zu of %zu, handles %zu of %zu out\n",
	    bossKept, boss, cordonKept, cordon, handleOut, handle);
	ASSERT_GT(boss, 500u);
	ASSERT_GT(cordon, 1000u);
	ASSERT_GT(handle, 1000u);
	EXPECT_GE(bossKept, 0.95 * boss);
	EXPECT_GE(cordonKept, 0.95 * cordon);
	EXPECT_GE(handleOut, 0.9 * handle);
}
TEST(Evidence, AMugScannedInsideUnfoldsWithTheAutoAxis)
{
	/* A mug as a real scan has it (the YCB mug is not in the shared data): a wall 40 mm in
	 * radius, 95 mm tall, its inside scanned 4 mm in, a flat base, a loop handle; 0.05 mm of
	 * noise, tilted 23 degrees and off the origin. Its inner wall is round too: it unfolds with
	 * --axis auto (refused before: 54 % of the points on round sections), the axis within 0.2
	 * degrees and 0.3 mm, the development's width within 3 % of the perimeter 2 pi 40 mm. */
	cloud::SyntheticRelic mug = makeRelic({.radius = [](double) { return 40.0; },
	    .heightMm = 95.0,
	    .points = 300000,
	    .noiseMm = 0.05,
	    .innerWallMm = 4.0,
	    .seed = 5,
	    .baseRadiusMm = 40.0,
	    .handleAnglesDeg = {0.0},
	    .handleSpanMm = 60.0,
	    .handleThicknessMm = 12.0});
	const Eigen::Vector3d axisTruth
	    = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 0.3, 0).normalized())
	    * Eigen::Vector3d::UnitZ();
	const Eigen::Matrix3f R
	    = Eigen::AngleAxisf(0.4f, Eigen::Vector3f(1, 0.3f, 0).normalized()).toRotationMatrix();
	const Eigen::Vector3f shift(30, -12, 7);
	for (auto &p : mug.cloud.points)
		p = R * p + shift;
	const UnfoldResult r = unfoldDefault(mug);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const double angle
	    = std::acos(std::min(1.0, std::abs(r.axis.direction.dot(axisTruth)))) * 180.0 / M_PI;
	/* The axis's distance from the true axis's point at mid-height. */
	const Eigen::Vector3d mid = (R * Eigen::Vector3f(0, 0, 47.5f) + shift).cast<double>();
	const Eigen::Vector3d off = mid - r.axis.origin;
	const double miss = (off - off.dot(r.axis.direction) * r.axis.direction).norm();
	float xMin = 1e9f, xMax = -1e9f;
	for (size_t k = 0; k < mug.z.size(); k++)
		if (mug.part[k] == static_cast<uint8_t>(cloud::RelicPart::Wall) && !mug.inner[k]
		    && r.part[k] == 0 && std::abs(mug.z[k] - 47.5) < 10.0) {
			xMin = std::min(xMin, r.x[k]);
			xMax = std::max(xMax, r.x[k]);
		}
	const double width = xMax - xMin, perimeter = 2.0 * M_PI * 40.0;
	std::printf("inlier share %.3f, axis %.3f deg and %.3f mm off, width %.1f of %.1f mm\n",
	    r.axis.inlierShare, angle, miss, width, perimeter);
	EXPECT_LT(angle, 0.2);
	EXPECT_LT(miss, 0.3);
	EXPECT_NEAR(width, perimeter, 0.03 * perimeter);
}
TEST(Evidence, ASparseCloudDevelopsAsADenseOne)
{
	/* A jar of 50,000 points (a quick scan, a decimated export): its meridian band holds few
	 * profile samples (40), and a spline with nearly as many control points across a gap of
	 * them was near-singular: control points 53 m out, every point developed 1.6 m up, max |D|
	 * 131 mm. Now the rows are in place: the development's height within 2 % of the profile's
	 * length and its mid-height width within 2 % of the perimeter; max |D| under 1 mm. */
	auto radius = [](double z) {
		return 45.0 + 12.0 * std::sin(M_PI * z / 160.0)
		    - 4.0 * std::exp(-std::pow((z - 150.0) / 8.0, 2));
	};
	const cloud::SyntheticRelic jar
	    = makeRelic({.radius = radius, .heightMm = 160.0, .points = 50000, .noiseMm = 0.02});
	UnfoldOptions o;
	o.rows = 40;
	o.cols = 120;
	o.axis.mode = AxisMode::Auto;
	const UnfoldResult r = unfoldCloud(jar.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	double length = 0.0;
	for (int k = 1; k <= 1600; k++) {
		const double z0 = 0.1 * (k - 1), z1 = 0.1 * k;
		length += std::hypot(radius(z1) - radius(z0), z1 - z0);
	}
	float yMin = 1e9f, yMax = -1e9f, xMin = 1e9f, xMax = -1e9f;
	for (size_t k = 0; k < jar.z.size(); k++) {
		yMin = std::min(yMin, r.y[k]);
		yMax = std::max(yMax, r.y[k]);
		if (std::abs(jar.z[k] - 80.0) < 3.0) {
			xMin = std::min(xMin, r.x[k]);
			xMax = std::max(xMax, r.x[k]);
		}
	}
	std::printf("height %.1f of %.1f mm, width %.1f of %.1f mm, max |D| %.3f mm\n", yMax - yMin,
	    length, xMax - xMin, 2.0 * M_PI * radius(80.0), r.maxAbsD);
	EXPECT_NEAR(yMax - yMin, length, 0.02 * length);
	EXPECT_NEAR(xMax - xMin, 2.0 * M_PI * radius(80.0), 0.02 * 2.0 * M_PI * radius(80.0));
	EXPECT_LT(r.maxAbsD, 1.0);
}

TEST(Evidence, TheMeridianGuidesReliefIsTrueAtTheMeridian)
{
	/* The paper's Fig. 18 reading (--guide meridian) on a held-out decorated bottle: its rows
	 * are tilted sections, so its development's (x, y) differs from the parallels' by design;
	 * its relief must not. Within 10 degrees of the meridian the relief correlates with the
	 * truth at 0.95 or more (0.15 on the vase before: it was measured from the section origins
	 * on the axis, a frame that jumped about 1.5 mm a row). */
	auto radius = [](double z) {
		return 35.0 + 18.0 * std::sin(z / 140.0 * M_PI) + 5.0 * std::cos(z / 30.0);
	};
	auto relief = [](double theta, double z) {
		const double band = 0.4 * std::exp(-std::pow((z - 70.0) / 1.5, 2));
		const double dots = std::cos(8.0 * theta) > 0.7
		    ? 0.3 * std::exp(-std::pow((z - 40.0) / 2.0, 2))
		    : 0.0;
		return band + dots - 0.3 * std::exp(-std::pow((z - 100.0) / 1.0, 2));
	};
	const cloud::SyntheticRelic bottle = makeRelic({.radius = radius,
	    .heightMm = 140.0,
	    .points = 300000,
	    .relief = relief,
	    .noiseMm = 0.01,
	    .seed = 31});
	UnfoldOptions o;
	o.rows = 40;
	o.cols = 120;
	o.guide = GuideMode::Meridian;
	const UnfoldResult r = unfoldCloud(bottle.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0, ss = 0;
	size_t n = 0;
	for (size_t k = 0; k < bottle.z.size(); k++) {
		if (std::abs(bottle.theta[k]) > 10.0 * M_PI / 180.0 || bottle.z[k] < 5.0
		    || bottle.z[k] > 135.0 || r.part[k] != 0)
			continue;
		const double a = r.relief[k], b = bottle.relief[k];
		sa += a;
		sb += b;
		saa += a * a;
		sbb += b * b;
		sab += a * b;
		ss += (a - b) * (a - b);
		n++;
	}
	ASSERT_GT(n, 5000u);
	const double cov = sab / n - sa / n * sb / n, va = saa / n - sa / n * sa / n,
		     vb = sbb / n - sb / n * sb / n;
	const double correlation = cov / std::sqrt(va * vb);
	std::printf("within 10 degrees of the meridian: relief correlation %.3f, RMS %.3f mm (%zu "
		    "points)\n",
	    correlation, std::sqrt(ss / n), n);
	EXPECT_GE(correlation, 0.95);
	/* The development's (x, y) against the parallels' (r theta, s): it differs by design, the
	 * rows being tilted sections (the figure docs/ARCHITECTURE.md gives). */
	double sxy = 0;
	size_t nxy = 0;
	for (size_t k = 0; k < bottle.z.size(); k++) {
		if (std::abs(bottle.theta[k]) > M_PI - 0.05 || r.part[k] != 0)
			continue;
		sxy += std::pow(r.x[k] - bottle.radiusAt[k] * bottle.theta[k], 2)
		    + std::pow(r.y[k] - bottle.s[k], 2);
		nxy++;
	}
	std::printf(
	    "the development's (x, y) against the parallels': %.1f mm RMS\n", std::sqrt(sxy / nxy));
}

namespace
{

/* A fragment of a jar's wall: the points of a whole jar within the arc and heights given,
 * tilted about X and moved, as a sherd lies on a scanner's table. */
cloud::PointCloud sherdOf(double arcDeg, double z0, double z1, double tiltRad, unsigned seed)
{
	const cloud::SyntheticRelic jar = makeRelic(
	    {.radius = [](double z) { return 70.0 + 10.0 * std::sin(z / 200.0 * M_PI); },
		.heightMm = 200.0,
		.points = 600000,
		.noiseMm = 0.02,
		.seed = seed});
	cloud::PointCloud sherd;
	const Eigen::Matrix3f R
	    = Eigen::AngleAxisf(static_cast<float>(tiltRad), Eigen::Vector3f::UnitX())
		  .toRotationMatrix();
	for (size_t k = 0; k < jar.z.size(); k++)
		if (std::abs(jar.theta[k]) <= 0.5 * arcDeg * M_PI / 180.0 && jar.z[k] >= z0
		    && jar.z[k] <= z1)
			sherd.points.push_back(R * jar.cloud.points[k] + Eigen::Vector3f(5, 8, -3));
	return sherd;
}

} // namespace

TEST(Evidence, ASherdGetsItsOwnAxisAtAutoNotAWrongOne)
{
	/* An 80 degree sherd took an axis 87 degrees off at 97 % "round sections" (issue 19): now
	 * the fragment's axis comes from its normals and profile, within half a degree of the true
	 * one, with its sd; a whole vessel with a missing 60 degrees (300 of 360) is still a whole
	 * vessel. */
	for (double tilt : {0.6, 1.2}) {
		const cloud::PointCloud sherd = sherdOf(80.0, 60.0, 120.0, tilt, 41);
		UnfoldOptions o;
		o.axis.mode = AxisMode::Auto;
		const AxisResult a = estimateAxis(sherd.points, o.axis, sherd.normals);
		ASSERT_TRUE(a.status.ok()) << a.status.message();
		EXPECT_TRUE(a.fragment);
		EXPECT_NEAR(a.arcDeg, 80.0, 3.0);
		const Eigen::Vector3d truth = Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitX()) * Eigen::Vector3d::UnitZ();
		const double offDeg = std::acos(std::min(1.0, std::abs(a.direction.dot(truth)))) * 180.0 / M_PI;
		EXPECT_LT(offDeg, 0.5);
		EXPECT_GT(a.sdDeg, 0.0);
		EXPECT_LE(offDeg, 2.0 * a.sdDeg + 0.05);
		std::printf("sherd tilted %.1f rad: axis %.3f deg off (sd %.3f deg, %.3f mm)\n", tilt, offDeg, a.sdDeg, a.sdMm);
		/* The unfolding takes it, and metadata.json carries the sd. */
		const UnfoldResult r = unfoldCloud(sherd, o);
		ASSERT_TRUE(r.status.ok()) << r.status.message();
		EXPECT_TRUE(r.axis.fragment);
		const nlohmann::json m = unfoldMetadata(o, r, RasterResult{}, OutputContext{});
		EXPECT_DOUBLE_EQ(m["axis"]["sd_deg"].get<double>(), r.axis.sdDeg);
		EXPECT_DOUBLE_EQ(m["axis"]["sd_mm"].get<double>(), r.axis.sdMm);
		EXPECT_NEAR(r.axis.direction.dot(a.direction), 1.0, 1e-9);
	}
	const cloud::PointCloud broken = sherdOf(300.0, 0.0, 200.0, 0.3, 42);
	UnfoldOptions o;
	o.axis.mode = AxisMode::Auto;
	const UnfoldResult r = unfoldCloud(broken, o);
	EXPECT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_FALSE(r.axis.fragment);
	EXPECT_FALSE(unfoldMetadata(o, r, RasterResult{}, OutputContext{})["axis"].contains("sd_deg"));
}

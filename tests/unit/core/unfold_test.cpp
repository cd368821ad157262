#include <cmath>

#include <gtest/gtest.h>

#include "relicscan/unfold/unfold.h"
#include "synthetic_relic.h"

using namespace relicscan;
using namespace relicscan::unfold;
using relicscan::test::makeRelic;
using relicscan::test::RelicSpec;

namespace {

struct Errors {
	double xyRms = 0.0, dRms = 0.0;
	size_t count = 0;
};

/* Developed (x, y) against the exact development (rho(s) * theta, s) and D against the true
 * relief, over the outer-wall points whose angle from the meridian is below maxAngle (the seam
 * at +-180 degrees belongs to either side). */
Errors compare(const test::SyntheticRelic &relic, const UnfoldResult &r, double rotateRad = 0.0,
	       double maxAngle = M_PI - 0.05)
{
	Errors e;
	double sxy = 0, sd = 0;
	for (size_t k = 0; k < relic.theta.size(); k++) {
		if (relic.inner[k])
			continue;
		const double rel = std::remainder(relic.theta[k] - rotateRad, 2 * M_PI);
		if (std::abs(rel) > maxAngle)
			continue;
		const double tx = relic.radiusAt[k] * rel, ty = relic.s[k];
		sxy += (r.x[k] - tx) * (r.x[k] - tx) + (r.y[k] - ty) * (r.y[k] - ty);
		sd += (r.d[k] - relic.relief[k]) * (r.d[k] - relic.relief[k]);
		e.count++;
	}
	e.xyRms = std::sqrt(sxy / e.count);
	e.dRms = std::sqrt(sd / e.count);
	return e;
}

UnfoldOptions fine(AxisMode axis = AxisMode::GivenZ)
{
	UnfoldOptions o;
	o.rows = 40;
	o.cols = 120;
	o.axis.mode = axis;
	return o;
}

/* Round bumps of the given height (mm) and radius (mm) at the given angles, half-way up. */
std::function<double(double, double)> bumps(std::vector<double> anglesDeg, double height,
					    double radiusMm, double surfaceRadius, double zc)
{
	return [=](double th, double z) {
		double v = 0.0;
		for (double a : anglesDeg) {
			const double dx = std::remainder(th - a * M_PI / 180.0, 2 * M_PI) * surfaceRadius;
			const double dz = z - zc;
			const double q = (dx * dx + dz * dz) / (radiusMm * radiusMm);
			if (q < 1.0)
				v += height * 0.5 * (1.0 + std::cos(M_PI * std::sqrt(q)));
		}
		return v;
	};
}

double vaseRadius(double z)
{
	return 40.0 + 8.0 * std::sin(M_PI * z / 120.0);
}

} // namespace

TEST(Unfold, CylinderDevelopsExactly)
{
	auto relic = makeRelic({.radius = [](double) { return 50.0; }, .heightMm = 120.0});
	auto r = unfoldCloud(relic.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.2) << "mm";
	EXPECT_LT(e.dRms, 0.05) << "mm";
	/* A cylinder develops without stretch along rows or meridians. */
	EXPECT_LT(r.distortionSummary.meridianMax, 1.001);
	EXPECT_NEAR(r.distortionSummary.rowMax, 1.0, 1e-3);
}

TEST(Unfold, ConeDevelopsExactly)
{
	auto relic = makeRelic({.radius = [](double z) { return 55.0 - 30.0 * z / 120.0; }, .heightMm = 120.0});
	auto r = unfoldCloud(relic.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.2) << "mm";
	EXPECT_LT(e.dRms, 0.05) << "mm";
	/* The paper's map keeps rows, so meridians away from the prime one are sheared. */
	EXPECT_GT(r.distortionSummary.meridianMax, 1.05);
}

TEST(Unfold, VaseWithReliefRecoversRelief)
{
	auto relic = makeRelic({.radius = vaseRadius,
				.heightMm = 120.0,
				.points = 300000,
				.relief = bumps({70, 150, 230, 300}, 0.4, 8.0, 46.0, 60.0)});
	auto r = unfoldCloud(relic.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.2) << "mm";
	EXPECT_LT(e.dRms, 0.05) << "mm";
	EXPECT_NEAR(r.maxAbsD, 0.4, 0.05);
}

TEST(Unfold, InnerWallIsIgnored)
{
	auto relic = makeRelic({.radius = vaseRadius, .heightMm = 120.0, .points = 300000, .innerWallMm = 4.0});
	auto r = unfoldCloud(relic.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.2) << "mm";
	EXPECT_LT(e.dRms, 0.05) << "mm";
	/* Inner-wall points lie about a wall thickness inside. */
	double sum = 0;
	size_t n = 0;
	for (size_t k = 0; k < relic.inner.size(); k++)
		if (relic.inner[k]) {
			sum += r.d[k];
			n++;
		}
	EXPECT_NEAR(sum / n, -4.0, 0.1);
}

TEST(Unfold, RotationMovesFeatureToMeridian)
{
	auto relic = makeRelic({.radius = vaseRadius,
				.heightMm = 120.0,
				.points = 200000,
				.relief = bumps({60}, 0.5, 6.0, 48.0, 60.0)});
	UnfoldOptions o;
	o.axis.mode = AxisMode::GivenZ;
	auto featureX = [&](const UnfoldResult &r) {
		double sx = 0;
		size_t n = 0;
		for (size_t k = 0; k < relic.relief.size(); k++)
			if (relic.relief[k] > 0.35) {
				sx += r.x[k];
				n++;
			}
		return sx / n;
	};
	Unfolder unfolder;
	unfolder.setCloud(relic.cloud);
	auto r0 = unfolder.run(o);
	ASSERT_TRUE(r0.status.ok()) << r0.status.message();
	EXPECT_NEAR(featureX(r0), 48.0 * 60.0 * M_PI / 180.0, 0.5); // rho * theta
	o.rotateDeg = 60.0;
	auto r1 = unfolder.run(o);
	ASSERT_TRUE(r1.status.ok());
	EXPECT_NEAR(featureX(r1), 0.0, 0.3);
	/* The cached re-run equals a fresh unfolding. */
	auto fresh = unfoldCloud(relic.cloud, o);
	double maxDiff = 0;
	for (size_t k = 0; k < fresh.x.size(); k++)
		maxDiff = std::max({maxDiff, std::abs(double(fresh.x[k] - r1.x[k])),
				    std::abs(double(fresh.d[k] - r1.d[k]))});
	EXPECT_LT(maxDiff, 1e-4);
}

TEST(Unfold, FilterKeepsTheGammaRange)
{
	auto relic = makeRelic({.radius = vaseRadius,
				.heightMm = 120.0,
				.points = 200000,
				.relief = bumps({90, 200}, 0.5, 8.0, 47.0, 60.0)});
	UnfoldOptions o = fine(); // fine columns: the chords' sag stays far below the relief
	o.filterLo = 0.5;
	auto r = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	/* Truth: the points whose relief is at least half the highest. */
	size_t truth = 0;
	for (double v : relic.relief)
		truth += v >= 0.25;
	EXPECT_NEAR(static_cast<double>(r.pointsKept), static_cast<double>(truth), 0.05 * truth);
	size_t count = 0;
	for (size_t k = 0; k < r.kept.size(); k++) {
		count += r.kept[k];
		EXPECT_EQ(r.kept[k] != 0, r.gamma[k] >= 0.5f);
	}
	EXPECT_EQ(count, r.pointsKept);
}

TEST(Unfold, SplitByMeridianGivesEqualSegments)
{
	auto relic = makeRelic({.radius = [](double z) { return 30.0 + 0.004 * z * z; }, .heightMm = 100.0});
	UnfoldOptions o = fine();
	o.rows = 10;
	o.split = SplitMode::Meridian;
	auto r = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const int stride = r.cols + 1;
	std::vector<double> seg;
	for (int i = 0; i < r.rows; i++)
		seg.push_back((r.controlPointsAligned[(i + 1) * stride] - r.controlPointsAligned[i * stride]).norm());
	for (double s : seg)
		EXPECT_NEAR(s, seg[0], 0.02);
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.3);
}

TEST(Unfold, CylinderAndConeMethods)
{
	auto cone = makeRelic({.radius = [](double z) { return 55.0 - 30.0 * z / 120.0; }, .heightMm = 120.0, .points = 100000});
	UnfoldOptions o;
	o.axis.mode = AxisMode::GivenZ;
	o.method = Method::Cone;
	auto r = unfoldCloud(cone.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	/* A true cone development is an isometry: distances from the apex are kept, and the angle
	 * theta maps to theta * sin(half apex angle). */
	const double b = -30.0 / 120.0, L = std::sqrt(1 + b * b), zApex = 55.0 / 30.0 * 120.0;
	const double rhoLow = zApex * L; // slant distance of the base rim from the apex
	double err = 0;
	for (size_t k = 0; k < cone.theta.size(); k++) {
		if (std::abs(cone.theta[k]) > 3.0)
			continue;
		const double rho = (zApex - cone.z[k]) * L, psi = cone.theta[k] * std::abs(b) / L;
		err = std::max({err, std::abs(r.x[k] - rho * std::sin(psi)),
				std::abs(r.y[k] - (rhoLow - rho * std::cos(psi)))});
		ASSERT_LT(std::abs(r.d[k]), 0.01);
	}
	EXPECT_LT(err, 0.05);

	auto cyl = makeRelic({.radius = [](double) { return 40.0; }, .heightMm = 80.0, .points = 50000});
	o.method = Method::Cylinder;
	auto c = unfoldCloud(cyl.cloud, o);
	ASSERT_TRUE(c.status.ok());
	double maxErr = 0;
	for (size_t k = 0; k < cyl.theta.size(); k++)
		maxErr = std::max({maxErr, std::abs(c.x[k] - 40.0 * cyl.theta[k]), std::abs(c.y[k] - cyl.z[k])});
	EXPECT_LT(maxErr, 0.05);
}

TEST(Unfold, CenterlineGuideFollowsBentRelic)
{
	/* A tube bent in the XZ plane: its centre line x = c(z); sections perpendicular to it. */
	auto straight = makeRelic({.radius = [](double) { return 25.0; }, .heightMm = 120.0, .points = 150000});
	cloud::PointCloud bent = straight.cloud;
	const double k = 0.0015; // centre line x = k (z - 60)^2: a gentle bend
	for (auto &p : bent.points) {
		const double z = p.z();
		p.x() += static_cast<float>(k * (z - 60.0) * (z - 60.0));
	}
	UnfoldOptions o;
	o.axis.mode = AxisMode::GivenZ;
	o.rows = 30;
	o.cols = 72;
	o.guide = GuideMode::Centerline;
	auto r = unfoldCloud(bent, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	/* The sections follow the bend: each section's control points surround the centre line. */
	const int stride = r.cols + 1;
	double worst = 0;
	for (int i = 1; i < r.rows; i++) {
		Eigen::Vector3d c = Eigen::Vector3d::Zero();
		for (int j = 0; j < r.cols; j++)
			c += r.controlPointsAligned[i * stride + j];
		c /= r.cols;
		worst = std::max(worst, std::abs(c.x() - k * (c.z() - 60.0) * (c.z() - 60.0)));
	}
	EXPECT_LT(worst, 0.5);
	/* The relief stays near zero: the tube is developed, not its bend. */
	double sd = 0;
	for (float d : r.d)
		sd += double(d) * d;
	EXPECT_LT(std::sqrt(sd / r.d.size()), 0.3);
}

TEST(Unfold, OptionsOutOfRangeAreRejected)
{
	auto relic = makeRelic({.radius = [](double) { return 30.0; }, .heightMm = 50.0, .points = 5000});
	UnfoldOptions o;
	o.rows = 0;
	EXPECT_EQ(unfoldCloud(relic.cloud, o).status.code(), StatusCode::InvalidArgument);
	o.rows = 1001;
	EXPECT_NE(unfoldCloud(relic.cloud, o).status.message().find("rows"), std::string::npos);
	o = {};
	o.cols = 2;
	EXPECT_NE(unfoldCloud(relic.cloud, o).status.message().find("cols"), std::string::npos);
	o = {};
	o.filterLo = 0.8;
	o.filterHi = 0.2;
	EXPECT_NE(unfoldCloud(relic.cloud, o).status.message().find("filter"), std::string::npos);
	o = {};
	o.filterHi = 1.5;
	EXPECT_EQ(unfoldCloud(relic.cloud, o).status.code(), StatusCode::InvalidArgument);
	cloud::PointCloud tiny;
	tiny.points.assign(20, Eigen::Vector3f(1, 2, 3));
	EXPECT_EQ(unfoldCloud(tiny, UnfoldOptions{}).status.code(), StatusCode::TooFewPoints);
}


TEST(Unfold, NormalsSeparateAThinInnerWall)
{
	/* An inner wall only 1 mm inside (closer than the wall gap the geometry alone can tell),
	 * told apart by its normals, which face the axis. */
	auto relic = makeRelic({.radius = [](double) { return 40.0; }, .heightMm = 80.0, .points = 120000, .innerWallMm = 1.0});
	for (size_t k = 0; k < relic.cloud.size(); k++) {
		const double th = relic.theta[k];
		const float sign = relic.inner[k] ? -1.0f : 1.0f;
		relic.cloud.normals.emplace_back(sign * std::cos(th), sign * std::sin(th), 0.0f);
	}
	UnfoldOptions o = fine();
	auto r = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const int stride = r.cols + 1;
	double worst = 0;
	for (int i = 0; i <= r.rows; i++)
		for (int j = 0; j < r.cols; j++) {
			const auto &p = r.controlPointsAligned[i * stride + j];
			worst = std::max(worst, std::abs(std::hypot(p.x(), p.y()) - 40.0));
		}
	EXPECT_LT(worst, 0.05); // on the outer wall (without the normals: 1.16 mm off, between the walls)
}

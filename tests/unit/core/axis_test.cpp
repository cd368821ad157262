#include <cmath>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "relicscan/unfold/axis_estimation.h"
#include "synthetic_relic.h"

using namespace relicscan;
using namespace relicscan::unfold;

namespace {

double angleDeg(const Eigen::Vector3d &a, const Eigen::Vector3d &b)
{
	return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180.0 / M_PI;
}

/* Distance from point p to the line through o along d. */
double lineDistance(const Eigen::Vector3d &p, const Eigen::Vector3d &o, const Eigen::Vector3d &d)
{
	const Eigen::Vector3d v = p - o;
	return (v - v.dot(d.normalized()) * d.normalized()).norm();
}

} // namespace

TEST(Axis, OffsetAndTiltedRelic)
{
	auto relic = test::makeRelic({.radius = [](double z) { return 40.0 + 8.0 * std::sin(M_PI * z / 120.0); },
				      .heightMm = 120.0,
				      .points = 150000,
				      .noiseMm = 0.05});
	const Eigen::Matrix3d R = Eigen::AngleAxisd(12.0 * M_PI / 180.0, Eigen::Vector3d(1, 2, 0).normalized())
					  .toRotationMatrix();
	const Eigen::Vector3d t(30.0, -20.0, 5.0);
	test::transformCloud(relic.cloud, R, t);
	AxisResult a = estimateAxis(relic.cloud.points);
	ASSERT_TRUE(a.status.ok()) << a.status.message();
	const Eigen::Vector3d trueDir = R * Eigen::Vector3d::UnitZ();
	EXPECT_LT(angleDeg(a.direction, trueDir), 0.1);
	EXPECT_GT(a.direction.dot(trueDir), 0.0); // points the way the input's +Z does
	/* Both ends of the relic's true axis lie on the estimated axis. */
	EXPECT_LT(lineDistance(t, a.origin, a.direction), 0.1);
	EXPECT_LT(lineDistance(R * Eigen::Vector3d(0, 0, 120) + t, a.origin, a.direction), 0.1);
	/* The origin is level with the lowest point, i.e. the base. */
	EXPECT_NEAR((a.origin - t).dot(trueDir), 0.0, 0.5);
	EXPECT_LT(a.scatter, 0.01);
}

TEST(Axis, UpsideDownInputPointsDown)
{
	auto relic = test::makeRelic({.radius = [](double) { return 30.0; }, .heightMm = 90.0, .points = 40000});
	test::transformCloud(relic.cloud, Eigen::AngleAxisd(M_PI - 0.2, Eigen::Vector3d::UnitX()).toRotationMatrix(),
			     Eigen::Vector3d::Zero());
	AxisResult a = estimateAxis(relic.cloud.points);
	ASSERT_TRUE(a.status.ok()) << a.status.message();
	EXPECT_GT(a.direction.z(), 0.0);
}

TEST(Axis, BoxIsNotRotational)
{
	std::mt19937 rng(3);
	std::uniform_real_distribution<double> u(-1.0, 1.0);
	std::vector<Eigen::Vector3f> pts;
	for (int k = 0; k < 30000; k++) {
		/* The sides of a 60 x 60 x 100 box. */
		const int face = k % 4;
		const double s = 30.0 * u(rng), z = 50.0 + 50.0 * u(rng);
		const double x = face == 0 ? 30.0 : face == 1 ? -30.0 : s;
		const double y = face == 2 ? 30.0 : face == 3 ? -30.0 : s;
		pts.emplace_back(x, y, z);
	}
	AxisResult a = estimateAxis(pts);
	EXPECT_EQ(a.status.code(), StatusCode::NotRotational);
	EXPECT_NE(a.status.message().find("not a relic of revolution"), std::string::npos);
}

TEST(Axis, CircleFitIsExactOnAnArc)
{
	std::vector<Eigen::Vector2d> pts;
	for (int k = 0; k < 50; k++) {
		const double a = 0.3 + 1.2 * k / 49.0; // a 70 degree arc
		pts.emplace_back(3.0 + 25.0 * std::cos(a), -7.0 + 25.0 * std::sin(a));
	}
	pts.emplace_back(10.0, 10.0); // one outlier
	CircleFit c = fitCircle(pts);
	ASSERT_TRUE(c.ok);
	EXPECT_NEAR(c.centre.x(), 3.0, 1e-3);
	EXPECT_NEAR(c.centre.y(), -7.0, 1e-3);
	EXPECT_NEAR(c.radius, 25.0, 1e-3);
}

namespace {

/* The estimated axis against the true one (the relic's Z moved by R, t): angle in degrees and the
 * largest distance of the true axis' points at z = 0 and z = height from the estimated line. */
struct AxisError {
	double angleDeg = 0.0, offsetMm = 0.0;
};

AxisError axisError(const AxisResult &a, const Eigen::Matrix3d &R, const Eigen::Vector3d &t, double height)
{
	AxisError e;
	e.angleDeg = angleDeg(a.direction, R * Eigen::Vector3d::UnitZ());
	e.offsetMm = std::max(lineDistance(t, a.origin, a.direction),
			      lineDistance(R * Eigen::Vector3d(0, 0, height) + t, a.origin, a.direction));
	return e;
}

/* Tilted by tiltDeg about an axis in the XY plane, moved by offsetMm sideways. */
Eigen::Matrix3d tilt(double tiltDeg)
{
	return Eigen::AngleAxisd(tiltDeg * M_PI / 180.0, Eigen::Vector3d(2, -1, 0).normalized()).toRotationMatrix();
}

/* A squat bowl: rim radius 80 mm, 45 mm tall, a flat base of radius 40 mm; the wall leaves the
 * base at dr/dz = 1.8 (flatter than 45 degrees) and ends vertical at the rim. */
double bowlRadius(double z)
{
	const double f = 1.0 - z / 45.0;
	return 40.0 + 40.0 * (1.0 - f * f);
}

} // namespace

TEST(Axis, SquatCanWithRecessedEnds)
{
	/* A tuna can: 86 mm across, 33 mm tall, its ends recessed 3 mm into the wall; the symmetry
	 * axis is its smallest principal axis. Tilted 20 degrees and off the origin. */
	auto can = test::makeRelic({.radius = [](double) { return 43.0; },
				    .heightMm = 33.0,
				    .points = 60000,
				    .noiseMm = 0.05,
				    .baseRadiusMm = 43.0,
				    .lidRadiusMm = 43.0,
				    .endInsetMm = 3.0});
	const Eigen::Matrix3d R = tilt(20.0);
	const Eigen::Vector3d t(12.0, -7.0, 3.0);
	test::transformCloud(can.cloud, R, t);
	AxisResult a = estimateAxis(can.cloud.points);
	ASSERT_TRUE(a.status.ok()) << a.status.message();
	const AxisError e = axisError(a, R, t, 33.0);
	EXPECT_LT(e.angleDeg, 0.1);
	EXPECT_LT(e.offsetMm, 0.1);
	EXPECT_GT(a.inlierShare, 0.9);
}

TEST(Axis, SquatBowlWithBaseOffsetAndTilted)
{
	auto bowl = test::makeRelic({.radius = bowlRadius, .heightMm = 45.0, .points = 120000, .noiseMm = 0.05,
				     .baseRadiusMm = 40.0});
	const Eigen::Matrix3d R = tilt(3.0);
	const Eigen::Vector3d t(3.0, 4.0, 0.0); // 5 mm off the origin
	test::transformCloud(bowl.cloud, R, t);
	AxisResult a = estimateAxis(bowl.cloud.points);
	ASSERT_TRUE(a.status.ok()) << a.status.message();
	const AxisError e = axisError(a, R, t, 45.0);
	EXPECT_LT(e.angleDeg, 0.1);
	EXPECT_LT(e.offsetMm, 0.1);
	EXPECT_GT(a.direction.dot(R * Eigen::Vector3d::UnitZ()), 0.0);
}

TEST(Axis, OvalAndHandledRelicsAreRelics)
{
	/* A jar 25 % out of round, and a mug with a handle: both relics, axis found. */
	auto oval = test::makeRelic({.radius = [](double z) { return 40.0 + 6.0 * std::sin(M_PI * z / 100.0); },
				     .heightMm = 100.0,
				     .points = 80000,
				     .ovality = 0.125});
	const Eigen::Matrix3d R = tilt(7.0);
	const Eigen::Vector3d t(-5.0, 2.0, 1.0);
	test::transformCloud(oval.cloud, R, t);
	AxisResult a = estimateAxis(oval.cloud.points);
	ASSERT_TRUE(a.status.ok()) << a.status.message();
	AxisError e = axisError(a, R, t, 100.0);
	EXPECT_LT(e.angleDeg, 0.1);
	EXPECT_LT(e.offsetMm, 0.1);

	auto mug = test::makeRelic({.radius = [](double) { return 40.0; },
				    .heightMm = 95.0,
				    .points = 80000,
				    .baseRadiusMm = 40.0,
				    .handleAnglesDeg = {0.0},
				    .handleSpanMm = 60.0,
				    .handleThicknessMm = 12.0});
	test::transformCloud(mug.cloud, R, t);
	a = estimateAxis(mug.cloud.points);
	ASSERT_TRUE(a.status.ok()) << a.status.message();
	e = axisError(a, R, t, 95.0);
	EXPECT_LT(e.angleDeg, 0.1);
	EXPECT_LT(e.offsetMm, 0.1);
}

TEST(Axis, TableSceneIsNotRotational)
{
	/* A table top (200 x 200 mm) with a small box on it: no relic of revolution. */
	std::mt19937 rng(5);
	std::uniform_real_distribution<double> u(-1.0, 1.0);
	std::vector<Eigen::Vector3f> pts;
	for (int k = 0; k < 30000; k++)
		pts.emplace_back(100.0 * u(rng), 100.0 * u(rng), 0.2 * u(rng));
	for (int k = 0; k < 10000; k++) {
		const int face = k % 4;
		const double s = 20.0 * u(rng), z = 30.0 + 30.0 * u(rng);
		pts.emplace_back(face == 0 ? 20.0 : face == 1 ? -20.0 : s, face == 2 ? 20.0 : face == 3 ? -20.0 : s, z);
	}
	AxisResult a = estimateAxis(pts);
	EXPECT_EQ(a.status.code(), StatusCode::NotRotational) << "inlier share " << a.inlierShare;
	EXPECT_NE(a.status.message().find("%"), std::string::npos);
}

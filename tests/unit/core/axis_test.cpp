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

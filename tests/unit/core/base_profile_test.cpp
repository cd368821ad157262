#include <cmath>

#include <gtest/gtest.h>

#include "base_profile.h"
#include "unfold_geometry.h"

using namespace relicscan::unfold;

namespace
{

/* A dense profile through the (radius, height) corners given, at angle rho. */
MeridianPolyline polyline(
    const std::vector<Eigen::Vector2d> &corners, double rho = 0.0, double step = 0.05)
{
	return relicscan::unfold::test::profilePolyline(corners, rho, step);
}

double radius(const Eigen::Vector3d &p)
{
	return std::hypot(p.x(), p.y());
}

} // namespace

TEST(MeridianPolyline, SamplesTheCurveAtTheDialsAngle)
{
	/* A degree-1 curve through (0, 0), (10, 0), (10, 20) (knots 0 0 .5 1 1): at 90 degrees its
	 * 5 samples are (0, r, z) at r, z = (0, 0) (5, 0) (10, 0) (10, 10) (10, 20), arc 0 5 10 20
	 * 30; a control point at a negative radius is clamped to the axis. */
	BSplineCurve c;
	c.degree = 1;
	c.knots = {0, 0, 0.5, 1, 1};
	c.controlPoints.resize(3, 2);
	c.controlPoints << -2, 0, 10, 0, 10, 20;
	const MeridianPolyline m = sampleMeridian(c, M_PI / 2, 4);
	ASSERT_EQ(m.p.size(), 5u);
	EXPECT_NEAR(m.p[0].norm(), 0.0, 1e-12);
	EXPECT_NEAR(m.p[1].y(), 4.0, 1e-12); // (-2 + 10) / 2
	EXPECT_NEAR(m.p[1].x(), 0.0, 1e-12);
	EXPECT_NEAR(m.p[3].y(), 10.0, 1e-12);
	EXPECT_NEAR(m.p[3].z(), 10.0, 1e-12);
	EXPECT_NEAR(m.arc[2], 10.0, 1e-12);
	EXPECT_NEAR(m.arc[4], 30.0, 1e-12);
}

TEST(MeridianPolyline, AtArcAndTheOuterCrossingOfAPlane)
{
	/* A rim folding back: out along z = 0 to r = 40, up to z = 30, in to r = 30 and down to
	 * z = 10. The plane z = 20 crosses it twice (r 40 and 30): the outer one; atArc walks the
	 * arc (clamped at the ends); a plane beyond the polyline gives the end nearer to it. */
	const MeridianPolyline m
	    = polyline({{0, 0}, {40, 0}, {40, 30}, {30, 30}, {30, 10}}, 0.0, 1.0);
	const Eigen::Vector3d hit
	    = crossPlane(m, Eigen::Vector3d(0, 0, 20), Eigen::Vector3d::UnitZ());
	EXPECT_NEAR(hit.x(), 40.0, 1e-9);
	EXPECT_NEAR(hit.z(), 20.0, 1e-9);
	EXPECT_NEAR(atArc(m, 55.0).z(), 15.0, 1e-9);
	EXPECT_NEAR(atArc(m, 75.0).x(), 35.0, 1e-9);
	EXPECT_NEAR(atArc(m, -1.0).x(), 0.0, 1e-12);
	EXPECT_NEAR(atArc(m, 1e6).z(), 10.0, 1e-12);
	EXPECT_NEAR(crossPlane(m, Eigen::Vector3d(0, 0, 50), Eigen::Vector3d::UnitZ()).z(), 10.0,
	    1e-12); // its last end: 40 mm off, the first 50
}

TEST(BaseProfile, ABaseFromTheAxisMeetsTheWallAtItsCorner)
{
	/* A flat base from the axis out to r = 40 at z = 0, then a wall leaning out to (60, 50):
	 * the base is found, its corner where the two lines meet (40, 0) to 1e-6 mm, the wall's
	 * direction (20, 50) / |(20, 50)| and the base's towards the axis; no refiner: the profile
	 * is the meridian as given. */
	const MeridianPolyline m = polyline({{0, 0}, {40, 0}, {60, 50}});
	BaseProfileOptions o;
	o.spacingMm = 0.5;
	const BaseProfile b = findBaseProfile(m, o, nullptr);
	ASSERT_GT(b.kBase, 0u);
	EXPECT_TRUE(b.haveCorner);
	EXPECT_FALSE(b.refinedCorner);
	EXPECT_NEAR(b.cornerRZ.x(), 40.0, 1e-6);
	EXPECT_NEAR(b.cornerRZ.y(), 0.0, 1e-6);
	EXPECT_NEAR(radius(b.profile.p[b.kBase]), 40.0, 0.05);
	const Eigen::Vector2d w = Eigen::Vector2d(20, 50).normalized();
	EXPECT_NEAR(b.cornerWallDir.dot(w), 1.0, 1e-9);
	EXPECT_NEAR(b.cornerBaseDir.x(), -1.0, 1e-9);
	EXPECT_EQ(b.profile.p.size(), m.p.size());
}

TEST(BaseProfile, TheRefinedCornerSharpensTheProfile)
{
	/* The spline rounds the corner; the refiner (the points' fit) puts it at (40, 0.2) with the
	 * base's line z = 0.2 and the wall straight up: the profile now passes through the corner
	 * exactly, runs along the base's line before it and up the wall after it, from the axis. */
	const MeridianPolyline m = polyline({{0, 0.2}, {37, 0.2}, {39.5, 1.0}, {40, 4}, {40, 30}});
	BaseProfileOptions o;
	o.spacingMm = 0.5;
	const BaseProfile b = findBaseProfile(m, o,
	    [](const Eigen::Vector2d &, const Eigen::Vector2d &, const Eigen::Vector2d &,
		const Eigen::Vector2d &, BaseCorner &out) {
		    out.point = {40.0, 0.2};
		    out.baseA = 0.2;
		    out.baseB = 0.0;
		    out.origin = {40.0, 0.0};
		    out.w = {0.0, 1.0};
		    out.n = {-1.0, 0.0};
		    out.tCorner = 0.2;
		    out.wallDir = {0.0, 1.0};
		    out.baseDir = {-1.0, 0.0};
		    return true;
	    });
	ASSERT_TRUE(b.refinedCorner);
	const Eigen::Vector3d &c = b.profile.p[b.kBase];
	EXPECT_NEAR(radius(c), 40.0, 1e-9);
	EXPECT_NEAR(c.z(), 0.2, 1e-9);
	EXPECT_NEAR(radius(b.profile.p.front()), 0.0, 1e-9);
	double worst = 0.0;
	for (size_t k = 0; k < b.profile.p.size(); k++) {
		const double r = radius(b.profile.p[k]), z = b.profile.p[k].z();
		if (k <= b.kBase)
			worst = std::max(worst, std::abs(z - 0.2));
		else if (z < 8.0)
			worst = std::max(worst, std::abs(r - 40.0));
	}
	EXPECT_LT(worst, 1e-9) << "mm off the base's line before the corner and the wall after it";
	for (size_t k = 1; k < b.profile.p.size(); k++)
		ASSERT_GE(b.profile.arc[k], b.profile.arc[k - 1]);
}

TEST(BaseProfile, NoBaseWhenTheProfileStartsOnTheWallOrTheFlatIsShort)
{
	/* A can's wall (the profile starts 43 mm out) and a base only 2 mm long on a 40 mm radius
	 * (under 10 % of it): no base. */
	BaseProfileOptions o;
	o.spacingMm = 0.5;
	EXPECT_EQ(findBaseProfile(polyline({{43, 0}, {43, 33}}), o, nullptr).kBase, 0u);
	EXPECT_EQ(
	    findBaseProfile(polyline({{0, 0}, {2, 0}, {40, 30}, {40, 60}}), o, nullptr).kBase, 0u);
}

TEST(BaseProfile, APlatesBaseEndsWhereItsFlatRimBendsAwayAMarkDoesNotEndIt)
{
	/* A plate: the base out to r = 40 at z = 0, the rim rising 15 mm over 80 mm (10.6 degrees,
	 * as flat as 20 degrees allows): the base ends at the bend (40, 0), which lasts. A base
	 * with a mark (a bump 0.4 mm high over 12 mm at r = 15) and a wall at r = 40: the mark
	 * bends the profile for a few mm only, and the base still ends at the wall. */
	BaseProfileOptions o;
	o.spacingMm = 0.5;
	const BaseProfile plate
	    = findBaseProfile(polyline({{0, 0}, {40, 0}, {120, 15}}), o, nullptr);
	ASSERT_TRUE(plate.haveCorner);
	EXPECT_NEAR(plate.cornerRZ.x(), 40.0, 0.05);
	EXPECT_NEAR(plate.cornerRZ.y(), 0.0, 0.01);
	std::vector<Eigen::Vector2d> marked;
	for (int k = 0; k <= 400; k++) {
		const double r = 0.1 * k, q = std::abs(r - 15.0) / 6.0;
		marked.emplace_back(r, q < 1.0 ? 0.2 * (1.0 + std::cos(M_PI * q)) : 0.0);
	}
	marked.emplace_back(40.0, 40.0);
	const BaseProfile cup = findBaseProfile(polyline(marked), o, nullptr);
	ASSERT_TRUE(cup.haveCorner);
	EXPECT_NEAR(cup.cornerRZ.x(), 40.0, 0.05);
}

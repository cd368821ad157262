#include <cmath>

#include <gtest/gtest.h>

#include "sections.h"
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

BSplineCurve line(const Eigen::Vector2d &a, const Eigen::Vector2d &b)
{
	return relicscan::unfold::test::lineCurve(a, b);
}

} // namespace

TEST(Sections, RiseSteadilyUnlessAStepIsUnderAFifthOfTheMeanStep)
{
	/* Heights 0, 10, 20, 30: steady; 0, 10, 11.9, 30 (a step of 1.9 < 2 mm, a fifth of the mean
	 * 10): not; a step down: not. */
	auto sections = [](std::vector<double> z) {
		Sections s;
		for (double h : z)
			s.origin.emplace_back(0.0, 0.0, h);
		return s;
	};
	EXPECT_TRUE(sectionsRiseSteadily(sections({0, 10, 20, 30}), 3));
	EXPECT_TRUE(sectionsRiseSteadily(sections({0, 10, 12.1, 30}), 3));
	EXPECT_FALSE(sectionsRiseSteadily(sections({0, 10, 11.9, 30}), 3));
	EXPECT_FALSE(sectionsRiseSteadily(sections({0, 20, 15, 30}), 3));
}

TEST(Sections, WithTheAxisLevelPlanesFromTheWallsLowestToItsHighestPoint)
{
	/* A cylinder's meridian (r 40, z 10..110) at 30 degrees, 4 rows: planes z = 10 + 25 i
	 * across the axis, P_i0 where the meridian crosses them, the frame the aligned X, Y. */
	const double rho = M_PI / 6;
	SectionPlan plan;
	plan.rows = 4;
	plan.angleRad = rho;
	const PlacedSections s = placeSections(
	    polyline({{40, 10}, {40, 110}}, rho), line({40, 10}, {40, 110}), {}, plan);
	ASSERT_EQ(s.sections.origin.size(), 5u);
	EXPECT_NEAR(s.zLow, 10.0, 1e-12);
	EXPECT_NEAR(s.zHigh, 110.0, 1e-12);
	for (int i = 0; i <= 4; i++) {
		EXPECT_NEAR((s.sections.origin[i] - Eigen::Vector3d(0, 0, 10 + 25.0 * i)).norm(),
		    0.0, 1e-9);
		EXPECT_NEAR((s.sections.tangent[i] - Eigen::Vector3d::UnitZ()).norm(), 0.0, 1e-12);
		EXPECT_NEAR((s.sections.e1[i] - Eigen::Vector3d::UnitX()).norm(), 0.0, 1e-12);
		EXPECT_NEAR((s.sections.e2[i] - Eigen::Vector3d::UnitY()).norm(), 0.0, 1e-12);
		EXPECT_NEAR(s.sections.meridianAngle[i], rho, 1e-12);
		const Eigen::Vector3d want(40 * std::cos(rho), 40 * std::sin(rho), 10 + 25.0 * i);
		EXPECT_NEAR((s.meridianPoints[i] - want).norm(), 0.0, 1e-9) << i;
	}
}

TEST(Sections, SplitAlongTheMeridianRowsCrossTheBaseThenClimbTheWall)
{
	/* A base from the axis to the corner (40, 0), then a wall to (40, 60); 6 rows, 2 across the
	 * base (at radii 0 and 20, the heights given), row 2 on the corner, the other 4 at equal
	 * arcs of the wall (z = 15, 30, 45, 60); every section level. */
	const MeridianPolyline m = polyline({{0, 0}, {40, 0}, {40, 60}});
	SectionPlan plan;
	plan.rows = 6;
	plan.split = SplitMode::Meridian;
	plan.kBase = static_cast<size_t>(
	    std::lower_bound(m.arc.begin(), m.arc.end(), 40.0 - 1e-9) - m.arc.begin());
	plan.haveCorner = plan.cornerRow = true;
	plan.cornerRZ = {40.0, 0.0};
	plan.nBase = 2;
	plan.wallStartArc = 40.0;
	plan.baseRowZ = {0.1, 0.2};
	const PlacedSections s = placeSections(m, line({0, 0}, {40, 60}), {}, plan);
	const std::vector<Eigen::Vector3d> want = {{0, 0, 0.1}, {20, 0, 0.2}, {40, 0, 0},
	    {40, 0, 15}, {40, 0, 30}, {40, 0, 45}, {40, 0, 60}};
	for (int i = 0; i <= 6; i++) {
		EXPECT_NEAR((s.meridianPoints[i] - want[i]).norm(), 0.0, 1e-9) << i;
		EXPECT_NEAR(s.sections.origin[i].z(), want[i].z(), 1e-9) << i;
		EXPECT_NEAR((s.sections.tangent[i] - Eigen::Vector3d::UnitZ()).norm(), 0.0, 1e-12);
	}
}

TEST(Sections, TheMeridianGuideCutsOrthogonallyToTheMeridian)
{
	/* Fig. 18 on a cone's meridian (r, z) from (50, 0) to (40, 40): each section's normal is
	 * the meridian's tangent (-10, 40) / |(-10, 40)| turned to the dial's angle, P_i0 at equal
	 * parameters lies in its plane, and the plane's origin is on the axis. */
	const double rho = 0.4;
	SectionPlan plan;
	plan.rows = 4;
	plan.angleRad = rho;
	plan.guide = GuideMode::Meridian;
	const PlacedSections s
	    = placeSections(polyline({{50, 0}, {40, 40}}, rho), line({50, 0}, {40, 40}), {}, plan);
	const Eigen::Vector2d tr = Eigen::Vector2d(-10, 40).normalized();
	const Eigen::Vector3d t(tr.x() * std::cos(rho), tr.x() * std::sin(rho), tr.y());
	for (int i = 0; i <= 4; i++) {
		EXPECT_NEAR((s.sections.tangent[i] - t).norm(), 0.0, 1e-9);
		const double r = 50.0 - 10.0 * i / 4, z = 40.0 * i / 4;
		EXPECT_NEAR(
		    (s.meridianPoints[i] - Eigen::Vector3d(r * std::cos(rho), r * std::sin(rho), z))
			.norm(),
		    0.0, 1e-9);
		EXPECT_NEAR((s.meridianPoints[i] - s.sections.origin[i]).dot(t), 0.0, 1e-9);
		EXPECT_NEAR(
		    std::hypot(s.sections.origin[i].x(), s.sections.origin[i].y()), 0.0, 1e-12);
		EXPECT_NEAR(s.sections.e1[i].dot(t), 0.0, 1e-12);
		EXPECT_NEAR(s.sections.e2[i].dot(t), 0.0, 1e-12);
	}
}

TEST(Sections, TheGuidesFootTangentAndTheReferenceFrame)
{
	/* A guide sampled down a line from (0, 0, 10) to (3, 0, 6): the foot of a point is its
	 * nearest sample, the tangent points up; the frame of Z is (X, Y), of X is (Y, Z). */
	GuideCurve g;
	for (int k = 0; k <= 10; k++) {
		g.p.emplace_back(0.3 * k, 0.0, 10.0 - 0.4 * k);
		g.arc.push_back(0.5 * k);
	}
	EXPECT_EQ(footOnGuide(g, Eigen::Vector3d(1.25, 5.0, 8.3)), 4u);
	const Eigen::Vector3d t = guideTangent(g, 4);
	EXPECT_NEAR((t - Eigen::Vector3d(-0.6, 0.0, 0.8)).norm(), 0.0, 1e-12);
	Eigen::Vector3d e1, e2;
	referenceFrame(Eigen::Vector3d::UnitZ(), e1, e2);
	EXPECT_NEAR((e1 - Eigen::Vector3d::UnitX()).norm() + (e2 - Eigen::Vector3d::UnitY()).norm(),
	    0.0, 1e-12);
	referenceFrame(Eigen::Vector3d::UnitX(), e1, e2);
	EXPECT_NEAR((e1 - Eigen::Vector3d::UnitY()).norm() + (e2 - Eigen::Vector3d::UnitZ()).norm(),
	    0.0, 1e-12);
}

TEST(Sections, AutoSplitsAlongTheMeridianWhereAQuarterOfTheWallRunsFlat)
{
	/* A plate's rim (10.6 degrees from flat), a can's wall (upright) and a wall whose lowest
	 * fifth flares within 20 degrees of flat: the meridian's split for the first only; past a
	 * base (wallStart) the base's flat does not count. */
	EXPECT_TRUE(chooseSplit(polyline({{40, 0}, {120, 15}}), 0));
	EXPECT_FALSE(chooseSplit(polyline({{43, 0}, {43, 33}}), 0));
	const MeridianPolyline flare = polyline({{40, 0}, {58.8, 3.4}, {60, 80}});
	const double flat = flare.arc.back() > 0 ? 19.1 / flare.arc.back() : 0.0;
	ASSERT_LT(flat, 0.25);
	EXPECT_FALSE(chooseSplit(flare, 0));
	const MeridianPolyline cup = polyline({{0, 0}, {40, 0}, {40, 60}});
	EXPECT_TRUE(chooseSplit(cup, 0)) << "the base counts from the profile's start";
	const size_t wallStart = static_cast<size_t>(
	    std::lower_bound(cup.arc.begin(), cup.arc.end(), 40.0) - cup.arc.begin());
	EXPECT_FALSE(chooseSplit(cup, wallStart));
}

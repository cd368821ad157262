#include <cmath>

#include <gtest/gtest.h>

#include "plan.h"
#include "unfold_geometry.h"

using namespace relicscan::unfold;

namespace
{

BSplineCurve line(const Eigen::Vector2d &a, const Eigen::Vector2d &b)
{
	return relicscan::unfold::test::lineCurve(a, b);
}

/* A plan by hand, as the stages before planSections leave it: the axis guide, the profile
 * through the corners, no base. */
UnfoldPlan handPlan(
    const std::vector<Eigen::Vector2d> &corners, int rows, int cols, SplitMode split)
{
	UnfoldPlan plan;
	plan.rows = rows;
	plan.cols = cols;
	plan.split = split;
	plan.profile = test::profilePolyline(corners);
	plan.meridian.curve = line(corners.front(), corners.back());
	plan.baseRowZ.clear();
	return plan;
}

/* The control grid with every column at the row's meridian point (what planRows reads). */
void gridAtMeridian(UnfoldPlan &plan)
{
	plan.grid.P.clear();
	for (const Eigen::Vector3d &p : plan.placed.meridianPoints)
		for (int j = 0; j <= plan.cols; j++)
			plan.grid.P.push_back(p);
}

} // namespace

TEST(Plan, ACylindersRowsFollowTheHeights)
{
	/* A cylinder's profile r = 40 mm, z 0..100, 5 rows by the guide: sections z = 20 i, rising
	 * steadily; the points find their rows by height (no lookup, rowArc all 0). */
	UnfoldPlan plan = handPlan({{40, 0}, {40, 100}}, 5, 12, SplitMode::Guide);
	planSections(plan, {});
	ASSERT_EQ(plan.placed.sections.origin.size(), 6u);
	for (int i = 0; i <= 5; i++)
		EXPECT_NEAR(plan.placed.sections.origin[i].z(), 20.0 * i, 1e-9);
	EXPECT_FALSE(plan.flatRows);
	gridAtMeridian(plan);
	planRows(plan);
	EXPECT_FALSE(plan.profileRows);
	EXPECT_FALSE(plan.needLookup);
	ASSERT_EQ(plan.rowArc.size(), 6u);
	for (double a : plan.rowArc)
		EXPECT_EQ(a, 0.0);
}

TEST(Plan, AFlatRimSplitAlongTheMeridianTakesRowsByTheProfilesArc)
{
	/* A wall r = 40, z 0..20, then a rim running out flat to r = 100 at z = 21: split along the
	 * meridian in 8 rows, the rim's sections barely rise, so the rows go by the profile's arc:
	 * row i's arc is i / 8 of the profile's (equal arcs), read back through the lookup within a
	 * dense sample (0.05 mm). */
	UnfoldPlan plan = handPlan({{40, 0}, {40, 20}, {100, 21}}, 8, 12, SplitMode::Meridian);
	planSections(plan, {});
	EXPECT_TRUE(plan.flatRows);
	gridAtMeridian(plan);
	plan.fits.wallGapMm = 1.5;
	planRows(plan);
	EXPECT_TRUE(plan.profileRows);
	EXPECT_TRUE(plan.needLookup);
	const double total = plan.profile.arc.back();
	EXPECT_NEAR(total, 20.0 + std::hypot(60.0, 1.0), 0.01);
	for (int i = 0; i <= 8; i++)
		EXPECT_NEAR(plan.rowArc[i], total * i / 8, 0.05) << i;
	/* The cylinder's peer takes no rows by arc (its rows are its own). */
	plan.method = Method::Cylinder;
	planRows(plan);
	EXPECT_FALSE(plan.profileRows);
}

TEST(Plan, ACylindersDevelopmentKeepsTheChordsAndTheMeridian)
{
	/* R = 40 mm, rows 10 mm apart, 12 columns: each row develops to chords 2 R sin(pi / 12) to
	 * either side of the meridian, rows 10 mm apart along it, one patch a cell. */
	const int rows = 4, cols = 12;
	UnfoldPlan plan;
	plan.rows = rows;
	plan.cols = cols;
	plan.grid.P = test::revolutionGrid(rows, cols, 10.0, [](double) { return 40.0; });
	planDevelopment(plan);
	EXPECT_EQ(plan.patches.size(), static_cast<size_t>(rows * cols));
	const double chord = 2.0 * 40.0 * std::sin(M_PI / cols);
	const int stride = cols + 1;
	for (int i = 0; i <= rows; i++) {
		EXPECT_NEAR(plan.developed.right[i * stride].y(), 10.0 * i, 1e-9);
		EXPECT_NEAR(plan.developed.right[i * stride].x(), 0.0, 1e-12);
		for (int j = 0; j < plan.developed.seam; j++)
			EXPECT_NEAR(
			    plan.developed.right[i * stride + j + 1].x(), chord * (j + 1), 1e-9)
			    << i << " " << j;
	}
}

TEST(Plan, StartsFromTheOptions)
{
	/* The dial in radians, the straight axis only for GuideMode::Axis. */
	UnfoldOptions o;
	o.rows = 7;
	o.cols = 90;
	o.rotateDeg = 90.0;
	o.guide = GuideMode::Meridian;
	o.method = Method::Cone;
	UnfoldPlan plan;
	startPlan(plan, o);
	EXPECT_EQ(plan.rows, 7);
	EXPECT_EQ(plan.cols, 90);
	EXPECT_NEAR(plan.angleRad, M_PI / 2, 1e-15);
	EXPECT_EQ(plan.guide, GuideMode::Meridian);
	EXPECT_EQ(plan.method, Method::Cone);
	EXPECT_FALSE(plan.axisGuide);
	o.guide = GuideMode::Axis;
	startPlan(plan, o);
	EXPECT_TRUE(plan.axisGuide);
}

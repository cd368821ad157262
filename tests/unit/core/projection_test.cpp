#include <array>
#include <cmath>

#include <gtest/gtest.h>

#include "projection.h"

using namespace relicscan::unfold;

namespace {

/* A control grid on a surface of revolution about Z with its sections (the straight axis: planes
 * z = i h, the aligned frame, the meridian at angle 0), patches, development and the smooth
 * surface of the relief (the true radius at every angle). */
struct RevolutionGrid {
	int rows = 0, cols = 0;
	double h = 0.0;
	std::vector<Eigen::Vector3d> P;
	Sections sec;
	std::vector<Patch> patches;
	PeerDevelopment peers;
	GridDevelopment developed;
	std::vector<float> reliefTable;
	std::vector<double> rowPos;

	ProjectionGrid view() const
	{
		ProjectionGrid g;
		g.rows = rows;
		g.cols = cols;
		g.sections = &sec;
		g.patches = patches;
		g.developed = &developed;
		g.peers = &peers;
		g.reliefTable = reliefTable;
		g.rowPos = rowPos;
		return g;
	}
	const Patch &patch(int i, int j) const { return patches[static_cast<size_t>(i) * cols + j]; }
};

template<typename Radius>
RevolutionGrid revolutionGrid(int rows, int cols, double h, Radius radius, Method method)
{
	RevolutionGrid g;
	g.rows = rows;
	g.cols = cols;
	g.h = h;
	for (int i = 0; i <= rows; i++)
		for (int j = 0; j <= cols; j++) {
			const double a = 2.0 * M_PI * (j % cols) / cols, z = i * h;
			g.P.emplace_back(radius(z) * std::cos(a), radius(z) * std::sin(a), z);
		}
	for (int i = 0; i <= rows; i++) {
		g.sec.origin.emplace_back(0.0, 0.0, i * h);
		g.sec.tangent.push_back(Eigen::Vector3d::UnitZ());
		g.sec.e1.push_back(Eigen::Vector3d::UnitX());
		g.sec.e2.push_back(Eigen::Vector3d::UnitY());
		g.sec.meridianAngle.push_back(0.0);
		g.rowPos.push_back(i * h);
		for (int k = 0; k <= kReliefAngles; k++)
			g.reliefTable.push_back(static_cast<float>(radius(i * h)));
	}
	g.patches = buildPatches(g.P, rows, cols);
	g.peers = fitPeers(g.P, rows, cols, 0.0, method);
	g.developed = developGrid(g.P, rows, cols, g.peers);
	return g;
}

/* The cloud of the given aligned points (the axis along Z). */
CylindricalCloud cloudOf(const std::vector<Eigen::Vector3d> &pts)
{
	CylindricalCloud c;
	for (const auto &p : pts) {
		c.x.push_back(static_cast<float>(p.x()));
		c.y.push_back(static_cast<float>(p.y()));
		c.z.push_back(static_cast<float>(p.z()));
		c.r.push_back(static_cast<float>(std::hypot(p.x(), p.y())));
		c.theta.push_back(static_cast<float>(std::atan2(p.y(), p.x())));
	}
	c.zMin = -1e9;
	c.zMax = 1e9;
	return c;
}

Eigen::Vector3d unitOutward(const Patch &patch)
{
	return patch.outward.normalized();
}

} // namespace

TEST(Projection, FootOnAFlatAndOnATwistedPatch)
{
	/* A flat 20 x 10 mm rectangle: the foot of q = P(u, v) + D n is (u, v), from any start. */
	const Patch flat({0, 0, 10}, {20, 0, 10}, {0, 0, 0}, {20, 0, 0});
	EXPECT_DOUBLE_EQ(flat.twist, 0.0);
	const Eigen::Vector3d n = flat.du(0.5).cross(flat.dv(0.5)).normalized();
	const Eigen::Vector3d q = flat.at(0.3, 0.8) + 2.5 * n;
	double u = 0.5, v = 0.5;
	ASSERT_TRUE(projectToPatch(flat, q, u, v));
	EXPECT_NEAR(u, 0.3, 1e-9);
	EXPECT_NEAR(v, 0.8, 1e-9);

	/* A hyperbolic paraboloid (corners 4 mm out of plane): q off the surface along the normal at
	 * the foot (u, v) = (0.65, 0.2), 1.5 mm, closer than the surface's curvature radius. The foot
	 * is found to the stated tolerance (kFootToleranceMm, with u and v in 20 mm cells). */
	const Patch twisted({0, 0, 20}, {20, 0, 24}, {0, 0, 4}, {20, 0, 0});
	EXPECT_GT(twisted.twist, 1.0);
	const double u0 = 0.65, v0 = 0.2;
	const Eigen::Vector3d nt = twisted.du(v0).cross(twisted.dv(u0)).normalized();
	const Eigen::Vector3d qt = twisted.at(u0, v0) + 1.5 * nt;
	u = 0.5;
	v = 0.5;
	ASSERT_TRUE(projectToPatch(twisted, qt, u, v));
	EXPECT_LT((twisted.at(u, v) - twisted.at(u0, v0)).norm(), kFootToleranceMm);
}

TEST(Projection, PointsOnACylindersFlatPatchesDevelopToTheirChordPosition)
{
	/* A cylinder R = 50 mm, 4 rows of 10 mm, 12 columns: each patch is a flat rectangle (the
	 * chords), developed by the paper to the rectangle [j c, (j + 1) c] x [i h, (i + 1) h] (c the
	 * chord) right of the meridian and to its mirror left of it. A point D off the patch at
	 * (u, v) develops to the foot's position, D along the patch's normal; its relief is its
	 * distance from the axis less R (the smooth surface is the cylinder). */
	const double R = 50.0, h = 10.0;
	const int rows = 4, cols = 12;
	const RevolutionGrid g = revolutionGrid(rows, cols, h, [R](double) { return R; }, Method::Paper);
	ASSERT_EQ(g.developed.seam, 6);
	const double chord = 2.0 * R * std::sin(M_PI / cols);
	struct Case {
		int i, j;
		double u, v, d;
	};
	const std::vector<Case> cases = {{0, 0, 0.25, 0.5, 0.0},  {1, 3, 0.9, 0.1, 0.4},	{2, 5, 0.5, 0.5, -0.3},
					 {3, 6, 0.1, 0.75, 1.2}, {1, 9, 0.6, 0.3, -1.0}, {2, 11, 0.95, 0.05, 0.2}};
	std::vector<Eigen::Vector3d> pts;
	for (const Case &c : cases)
		pts.push_back(g.patch(c.i, c.j).at(c.u, c.v) + c.d * unitOutward(g.patch(c.i, c.j)));
	ProjectionOptions po;
	po.thetaIsAngle = true;
	const ProjectionResult r = projectPoints(cloudOf(pts), g.view(), po);
	ASSERT_EQ(r.x.size(), pts.size());
	for (size_t k = 0; k < cases.size(); k++) {
		const Case &c = cases[k];
		const double x = c.j < g.developed.seam ? (c.j + c.u) * chord : -(cols - c.j - c.u) * chord;
		const double y = (c.i + 1 - c.v) * h;
		SCOPED_TRACE(k);
		EXPECT_EQ(r.cell[k], c.i * cols + c.j);
		EXPECT_NEAR(r.x[k], x, 2e-4); // mm: float output and the foot's tolerance
		EXPECT_NEAR(r.y[k], y, 2e-4);
		EXPECT_NEAR(r.d[k], c.d, 2e-4);
		EXPECT_NEAR(r.relief[k], std::hypot(pts[k].x(), pts[k].y()) - R, 2e-4);
		EXPECT_EQ(r.beyondRows[k], 0);
	}
}

TEST(Projection, PointsBeyondTheFirstAndLastRowsAreFlaggedAndExtrapolated)
{
	/* The same cylinder: a point below row 0 or above the last row lies outside every patch. It
	 * is flagged, and its foot goes on along the end row's (flat) patch: y below 0 or above the
	 * top, at most 3 rows past the end. */
	const double R = 50.0, h = 10.0;
	const int rows = 4, cols = 12;
	const RevolutionGrid g = revolutionGrid(rows, cols, h, [R](double) { return R; }, Method::Paper);
	const double chord = 2.0 * R * std::sin(M_PI / cols);
	const Eigen::Vector3d n = unitOutward(g.patch(0, 2));
	const Eigen::Vector3d mid = g.patch(0, 2).at(0.5, 0.5); // z = 5
	const std::vector<Eigen::Vector3d> pts = {
		mid - Eigen::Vector3d(0, 0, 12.0) + 0.3 * n,       // 7 mm below row 0
		mid + Eigen::Vector3d(0, 0, 40.0) + 0.3 * n,       // 5 mm above the last row (z = 40)
		mid + Eigen::Vector3d(0, 0, 95.0),                 // 60 mm above: 3 rows at most
		mid + Eigen::Vector3d(0, 0, 20.0) - 0.2 * n,       // inside, row 2
	};
	ProjectionOptions po;
	po.thetaIsAngle = true;
	const ProjectionResult r = projectPoints(cloudOf(pts), g.view(), po);
	const double x = 2.5 * chord;
	EXPECT_EQ(r.beyondRows[0], 1);
	EXPECT_EQ(r.cell[0], 0 * cols + 2);
	EXPECT_NEAR(r.x[0], x, 2e-4);
	EXPECT_NEAR(r.y[0], -7.0, 2e-4);
	EXPECT_NEAR(r.d[0], 0.3, 2e-4);
	EXPECT_EQ(r.beyondRows[1], 1);
	EXPECT_EQ(r.cell[1], 3 * cols + 2);
	EXPECT_NEAR(r.x[1], x, 2e-4);
	EXPECT_NEAR(r.y[1], 45.0, 2e-4);
	EXPECT_NEAR(r.d[1], 0.3, 2e-4);
	EXPECT_EQ(r.beyondRows[2], 1);
	EXPECT_NEAR(r.y[2], 40.0 + 3 * h, 2e-4);
	EXPECT_EQ(r.beyondRows[3], 0);
	EXPECT_EQ(r.cell[3], 2 * cols + 2);
	EXPECT_NEAR(r.y[3], 25.0, 2e-4);
	EXPECT_NEAR(r.d[3], -0.2, 2e-4);
}

TEST(Projection, CylinderPeerDevelopsByArcAndHeight)
{
	/* The cylinder peer of the same grid: x = R phi (phi from the meridian in (-pi, pi]),
	 * y = z, D = r - R, the cell by the angle's column and the height's row; R is the mean
	 * control radius, here the cylinder's. */
	const double R = 50.0, h = 10.0;
	const int rows = 4, cols = 12;
	const RevolutionGrid g = revolutionGrid(rows, cols, h, [R](double) { return R; }, Method::Cylinder);
	EXPECT_NEAR(g.peers.cylR, R, 1e-9);
	const std::vector<std::array<double, 3>> polar = {
		{0.3, 4.0, 0.0}, {1.7, 17.5, 0.5}, {3.0, 33.0, -0.4}, {-0.8, 21.0, 1.1}, {-2.9, 38.0, 0.05}};
	std::vector<Eigen::Vector3d> pts;
	for (const auto &[phi, z, d] : polar)
		pts.emplace_back((R + d) * std::cos(phi), (R + d) * std::sin(phi), z);
	ProjectionOptions po;
	po.method = Method::Cylinder;
	const ProjectionResult r = projectPoints(cloudOf(pts), g.view(), po);
	for (size_t k = 0; k < polar.size(); k++) {
		const auto &[phi, z, d] = polar[k];
		SCOPED_TRACE(k);
		const double around = phi < 0 ? phi + 2.0 * M_PI : phi;
		EXPECT_EQ(r.cell[k], static_cast<int>(z / h) * cols + static_cast<int>(around / (2.0 * M_PI) * cols));
		EXPECT_NEAR(r.x[k], R * phi, 2e-4);
		EXPECT_NEAR(r.y[k], z, 2e-4);
		EXPECT_NEAR(r.d[k], d, 2e-4);
		EXPECT_NEAR(r.relief[k], d, 2e-4);
		EXPECT_EQ(r.beyondRows[k], 0);
	}
}

#include <cmath>

#include <gtest/gtest.h>

#include "development.h"
#include "unfold_geometry.h"

using namespace relicscan::unfold;

using relicscan::unfold::test::revolutionGrid;

TEST(Development, PaperGridKeepsChordsAndMeridianSegments)
{
	/* A cylinder of radius 50 mm: each cell's row edge is the chord 2 R sin(pi / c), each
	 * meridian segment the row height; right of the meridian x grows to the seam, left of it
	 * x falls from the last column. */
	const int rows = 4, cols = 12, stride = cols + 1;
	const auto P = revolutionGrid(rows, cols, 10.0, [](double) { return 50.0; });
	const PeerDevelopment peers = fitPeers(P, rows, cols, 0.0, Method::Paper);
	const GridDevelopment g = developGrid(P, rows, cols, peers);
	EXPECT_EQ(g.seam, 6);
	const double chord = 2.0 * 50.0 * std::sin(M_PI / cols);
	for (int i = 0; i <= rows; i++) {
		for (int j = 0; j <= g.seam; j++) {
			EXPECT_NEAR(g.right[i * stride + j].x(), j * chord, 1e-9);
			EXPECT_NEAR(g.right[i * stride + j].y(), 10.0 * i, 1e-9);
		}
		for (int j = g.seam; j <= cols; j++) {
			EXPECT_NEAR(g.left[i * stride + j].x(), -(cols - j) * chord, 1e-9);
			EXPECT_NEAR(g.left[i * stride + j].y(), 10.0 * i, 1e-9);
		}
	}
}

TEST(Development, ConePeerIsAnIsometricSector)
{
	/* r = 55 - 0.25 z: the fitted cone is the cone itself, each node's D is 0 and its developed
	 * distance from the apex's image (0, rho_low) is its slant distance from the apex. */
	const int rows = 6, cols = 24, stride = cols + 1;
	const auto P = revolutionGrid(rows, cols, 20.0, [](double z) { return 55.0 - 0.25 * z; });
	const PeerDevelopment peers = fitPeers(P, rows, cols, 0.0, Method::Cone);
	EXPECT_NEAR(peers.coneA, 55.0, 1e-9);
	EXPECT_NEAR(peers.coneB, -0.25, 1e-12);
	const double L = std::sqrt(1.0 + 0.25 * 0.25), zApex = 55.0 / 0.25;
	EXPECT_NEAR(peers.coneRhoLow, zApex * L, 1e-9);
	const GridDevelopment g = developGrid(P, rows, cols, peers);
	for (int i = 0; i <= rows; i++)
		for (int j = 0; j <= cols; j++) {
			float d = 1.0f;
			const Eigen::Vector2d xy
			    = peers.develop(P[i * stride + j], 2.0 * M_PI * j / cols, d);
			EXPECT_NEAR(d, 0.0f, 1e-5f);
			const double slant = (zApex - 20.0 * i) * L;
			EXPECT_NEAR(
			    (xy - Eigen::Vector2d(0.0, peers.coneRhoLow)).norm(), slant, 1e-9);
			EXPECT_NEAR((g.right[i * stride + j] - xy).norm(), 0.0, 1e-12);
		}
	/* The sector's angle: a full turn (the meridian's right side to its left side) develops to
	 * 2 pi |b| / L, half a turn to half of it. */
	const Eigen::Vector2d a = g.right[0] - Eigen::Vector2d(0.0, peers.coneRhoLow);
	const Eigen::Vector2d b = g.left[0] - Eigen::Vector2d(0.0, peers.coneRhoLow);
	EXPECT_NEAR(std::acos(a.normalized().dot(b.normalized())), 2.0 * M_PI * 0.25 / L, 1e-9);
	const Eigen::Vector2d half = g.right[cols / 2] - Eigen::Vector2d(0.0, peers.coneRhoLow);
	EXPECT_NEAR(std::acos(a.normalized().dot(half.normalized())), M_PI * 0.25 / L, 1e-9);
}

TEST(Development, CylinderPeerUnrollsAtTheMeanRadius)
{
	const int rows = 3, cols = 8, stride = cols + 1;
	const auto P = revolutionGrid(rows, cols, 15.0, [](double z) { return 40.0 + 0.01 * z; });
	const PeerDevelopment peers = fitPeers(P, rows, cols, 5.0, Method::Cylinder);
	EXPECT_NEAR(peers.cylR, 40.0 + 0.01 * 22.5, 1e-9); // the mean of the rows' radii
	const GridDevelopment g = developGrid(P, rows, cols, peers);
	for (int i = 0; i <= rows; i++)
		for (int j = 0; j <= cols; j++) {
			EXPECT_NEAR(
			    g.right[i * stride + j].x(), peers.cylR * 2.0 * M_PI * j / cols, 1e-9);
			EXPECT_NEAR(g.left[i * stride + j].x(),
			    peers.cylR * (2.0 * M_PI * j / cols - 2.0 * M_PI), 1e-9);
			EXPECT_NEAR(g.right[i * stride + j].y(), 15.0 * i - 5.0, 1e-9);
		}
}

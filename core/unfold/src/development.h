#pragma once

#include <vector>

#include <Eigen/Core>

#include "relicscan/unfold/unfold.h"

namespace relicscan::unfold {

/* The analytic peers of the paper's development, fitted to the control grid (aligned frame, the
 * axis along Z): the cylinder (x = R phi, y = z - zLow, D = r - R, R the mean control radius) and
 * the true cone r = a + b z (least squares over the control points; an isometric sector; a cone
 * with |b| < 1e-4 is the cylinder of radius a). */
struct PeerDevelopment {
	Method method = Method::Paper;
	double zLow = 0.0;
	double cylR = 0.0;
	double coneA = 0.0, coneB = 0.0, coneL = 1.0, coneZa = 0.0, coneRhoLow = 0.0;
	bool coneIsCylinder = true;

	/* The developed (x, y) of an aligned point phi radians from the prime meridian (in
	 * (-pi, pi], or the side asked for); its D in d. */
	Eigen::Vector2d develop(const Eigen::Vector3d &p, double phi, float &d) const;
};

/* P: (rows + 1) x (cols + 1) control points, row-major (column cols repeats column 0). */
PeerDevelopment fitPeers(const std::vector<Eigen::Vector3d> &P, int rows, int cols, double zLow, Method method);

/* The developed control grid (paper 3.4): with the paper's method y_0 = 0, y_(i+1) = y_i +
 * |P_(i+1)0 P_i0| and along each row x accumulates |P_ij P_i(j+1)| to the right of the meridian
 * for columns up to the seam and to the left (negative) from the last column down to it; with a
 * peer, each node developed by it (phi 2 pi j / cols on the right, that less 2 pi on the left). */
struct GridDevelopment {
	int seam = 0; // cells j < seam develop to the right, the others to the left
	std::vector<Eigen::Vector2d> right, left; // (rows + 1) x (cols + 1)
};

GridDevelopment developGrid(const std::vector<Eigen::Vector3d> &P, int rows, int cols, const PeerDevelopment &peers);

} // namespace relicscan::unfold

#pragma once

#include <vector>

#include <Eigen/Core>

#include "relicscan/common/status.h"
#include "relicscan/unfold/bspline.h"

namespace relicscan::unfold {

/* A cloud in the axis-aligned frame (axis = Z, z >= 0), in cylindrical coordinates. */
struct CylindricalCloud {
	std::vector<float> x, y;        // aligned coordinates
	std::vector<float> r, theta, z; // theta in (-pi, pi], counter-clockwise from +X seen from +Z (to 2e-6 rad)
	std::vector<uint8_t> inward;    // 1: the point's normal faces the axis (an inner wall); may be empty
	/* 1: the point belongs to an appendage (a handle, lug or spout: outside the surface of
	 * revolution over part of the circle at its height); 2 + l: to the l-th flat end inside the
	 * wall (a can's recessed base or lid, an inner floor); may be empty. The meridian and the
	 * section fits leave these points out. */
	std::vector<uint8_t> appendage;
	double spacingMm = 1.0;         // typical distance between neighbouring points
	double zMin = 0.0, zMax = 0.0;
	double maxRadius = 0.0;
	size_t size() const { return r.size(); }
};

struct MeridianOptions {
	double angleRad = 0.0;      // where the prime meridian lies (the user's dial)
	double halfWidthMm = 0.0;   // 0: derived from the point spacing
	size_t minPoints = 60;      // widen the band until this many points qualify
	double wallGapMm = 0.0;     // 0: derived; gap that separates the outer wall from an inner one
	double knotSpacingMm = 5.0; // B-spline control point spacing along the profile
	/* The outline's bins of polar angle over the band's own angles, not the half turn: a short
	 * fragment far from the axis (a dish's rim sherd) spans a few degrees of it seen from the
	 * axis, and the half turn's bins left it 2 to 5 samples. */
	bool binsOverBand = false;
};

struct MeridianResult {
	Status status;
	std::vector<Eigen::Vector2d> profile; // (radius, height) samples of the outer profile, ordered along it
	double halfWidthMm = 0.0;             // the band actually used
	size_t bandPoints = 0;                // points in the band (paper eq. 1)
	BSplineCurve curve;                   // (radius, height) over [0, 1], bottom to top
	double curveRmsMm = 0.0;
};

/* Paper 3.2 and 3.3: the points with x >= 0 and |y| <= eps after turning the cloud by -angle,
 * their outer profile ordered along the outline (binned by the polar angle about a point on the
 * axis, so flat bases and bowls order correctly), and a least-squares cubic B-spline through it. */
MeridianResult extractPrimeMeridian(const CylindricalCloud &cloud, const MeridianOptions &options = {});

} // namespace relicscan::unfold

#pragma once

#include <cmath>
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "relicscan/unfold/bspline.h"

namespace relicscan::unfold
{

/* The meridian curve as a dense 3D polyline at the dial's angle. */
struct MeridianPolyline {
	std::vector<Eigen::Vector3d> p;
	std::vector<double> arc; // cumulative arc length
};

/* samples + 1 points of the (radius, height) curve over [0, 1], at angleRad about Z (a negative
 * radius is clamped to the axis). */
MeridianPolyline sampleMeridian(const BSplineCurve &curve, double angleRad, int samples = 4000);

/* The point where the meridian crosses a plane (origin o, normal t); of several, the one
 * farthest from the plane's origin (the outer profile). Falls back to the nearest end. */
Eigen::Vector3d crossPlane(
    const MeridianPolyline &m, const Eigen::Vector3d &o, const Eigen::Vector3d &t);

/* Sample k's distance from the axis. */
inline double radiusAt(const MeridianPolyline &m, size_t k)
{
	return std::hypot(m.p[k].x(), m.p[k].y());
}

/* The first sample after k at least mm of arc past it (the last sample if none). */
size_t sampleAfter(const MeridianPolyline &m, size_t k, double mm);

/* The point at arc length s along the polyline (clamped to its ends). */
Eigen::Vector3d atArc(const MeridianPolyline &m, double s);

} // namespace relicscan::unfold

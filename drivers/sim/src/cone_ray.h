#pragma once

#include <cmath>

#include <Eigen/Core>

namespace relicscan::sim
{

/* The ray o + t d against the cone about Z whose radius is a at o's height and grows by k per
 * unit of height: the roots t of A t^2 + B t + C = 0 (none, one when A vanishes, or two, the
 * smaller first). Returns how many. The relic's and the sherd's surfaces share it. */
inline int coneRayRoots(
    const Eigen::Vector3d &o, const Eigen::Vector3d &d, double a, double k, double roots[2])
{
	const double A = d.x() * d.x() + d.y() * d.y() - k * k * d.z() * d.z();
	const double B = 2.0 * (o.x() * d.x() + o.y() * d.y() - k * a * d.z());
	const double C = o.x() * o.x() + o.y() * o.y() - a * a;
	int n = 0;
	if (std::fabs(A) < 1e-12) {
		if (std::fabs(B) > 1e-12)
			roots[n++] = -C / B;
		return n;
	}
	const double disc = B * B - 4 * A * C;
	if (disc < 0)
		return 0;
	const double sq = std::sqrt(disc);
	roots[n++] = (-B - sq) / (2 * A);
	roots[n++] = (-B + sq) / (2 * A);
	return n;
}

} // namespace relicscan::sim

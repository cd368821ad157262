#pragma once

#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "meridian_polyline.h"
#include "relicscan/unfold/bspline.h"

/* Exact geometry for the unfolding's stage tests: a control grid on a surface of revolution and a
 * dense profile polyline through given corners. */
namespace relicscan::unfold::test
{

/* A control grid on a surface of revolution about Z: rows + 1 sections at z = i h, cols + 1
 * columns (the last repeats the first), radius r(z); row-major. */
template<typename Radius>
std::vector<Eigen::Vector3d> revolutionGrid(int rows, int cols, double h, Radius r)
{
	std::vector<Eigen::Vector3d> P;
	for (int i = 0; i <= rows; i++)
		for (int j = 0; j <= cols; j++) {
			const double a = 2.0 * M_PI * (j % cols) / cols, z = i * h;
			P.emplace_back(r(z) * std::cos(a), r(z) * std::sin(a), z);
		}
	return P;
}

/* A polyline in the half-plane at angle rho through the (radius, height) corners given, sampled
 * every step mm (at least), with its arc length. */
inline MeridianPolyline profilePolyline(
    const std::vector<Eigen::Vector2d> &corners, double rho = 0.0, double step = 0.05)
{
	MeridianPolyline m;
	auto push = [&](const Eigen::Vector2d &q) {
		const Eigen::Vector3d p(q.x() * std::cos(rho), q.x() * std::sin(rho), q.y());
		m.arc.push_back(m.p.empty() ? 0.0 : m.arc.back() + (p - m.p.back()).norm());
		m.p.push_back(p);
	};
	push(corners[0]);
	for (size_t c = 1; c < corners.size(); c++) {
		const int n
		    = static_cast<int>(std::ceil((corners[c] - corners[c - 1]).norm() / step));
		for (int k = 1; k <= n; k++)
			push(corners[c - 1] + (corners[c] - corners[c - 1]) * k / n);
	}
	return m;
}

/* A degree-1 B-spline in (radius, height) through two points (a meridian's curve where the
 * stage reads the dense profile). */
inline BSplineCurve lineCurve(const Eigen::Vector2d &a, const Eigen::Vector2d &b)
{
	BSplineCurve c;
	c.degree = 1;
	c.knots = {0, 0, 1, 1};
	c.controlPoints.resize(2, 2);
	c.controlPoints << a.x(), a.y(), b.x(), b.y();
	return c;
}

} // namespace relicscan::unfold::test

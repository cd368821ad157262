#include "meridian_polyline.h"

#include <algorithm>
#include <cmath>

namespace relicscan::unfold
{

MeridianPolyline sampleMeridian(const BSplineCurve &curve, double angleRad, int samples)
{
	MeridianPolyline m;
	m.p.resize(samples + 1);
	m.arc.resize(samples + 1, 0.0);
	const double c = std::cos(angleRad), s = std::sin(angleRad);
	for (int k = 0; k <= samples; k++) {
		const Eigen::VectorXd rz = curve.evaluate(static_cast<double>(k) / samples);
		const double r = std::max(0.0, rz(0));
		m.p[k] = Eigen::Vector3d(r * c, r * s, rz(1));
		if (k > 0)
			m.arc[k] = m.arc[k - 1] + (m.p[k] - m.p[k - 1]).norm();
	}
	return m;
}

Eigen::Vector3d crossPlane(
    const MeridianPolyline &m, const Eigen::Vector3d &o, const Eigen::Vector3d &t)
{
	double best = -1.0;
	Eigen::Vector3d hit = Eigen::Vector3d::Zero();
	double prev = (m.p[0] - o).dot(t);
	if (prev == 0.0) {
		hit = m.p[0];
		best = (m.p[0] - o).norm();
	}
	for (size_t k = 1; k < m.p.size(); k++) {
		const double cur = (m.p[k] - o).dot(t);
		if ((prev <= 0.0 && cur >= 0.0) || (prev >= 0.0 && cur <= 0.0)) {
			const double f = prev == cur ? 0.0 : prev / (prev - cur);
			const Eigen::Vector3d p = m.p[k - 1] + f * (m.p[k] - m.p[k - 1]);
			const double dist = (p - o).norm();
			if (dist > best) {
				best = dist;
				hit = p;
			}
		}
		prev = cur;
	}
	if (best >= 0.0)
		return hit;
	const double d0 = std::abs((m.p.front() - o).dot(t)),
		     d1 = std::abs((m.p.back() - o).dot(t));
	return d0 < d1 ? m.p.front() : m.p.back();
}

Eigen::Vector3d atArc(const MeridianPolyline &m, double s)
{
	auto it = std::lower_bound(m.arc.begin(), m.arc.end(), s);
	if (it == m.arc.begin())
		return m.p.front();
	if (it == m.arc.end())
		return m.p.back();
	const size_t k = static_cast<size_t>(it - m.arc.begin());
	const double span = m.arc[k] - m.arc[k - 1];
	const double f = span > 0 ? (s - m.arc[k - 1]) / span : 0.0;
	return m.p[k - 1] + f * (m.p[k] - m.p[k - 1]);
}

size_t sampleAfter(const MeridianPolyline &m, size_t k, double mm)
{
	if (k + 1 >= m.p.size())
		return m.p.empty() ? 0 : m.p.size() - 1;
	const auto it = std::lower_bound(m.arc.begin() + k + 1, m.arc.end() - 1, m.arc[k] + mm);
	return static_cast<size_t>(it - m.arc.begin());
}

} // namespace relicscan::unfold

#include "development.h"

#include <algorithm>
#include <cmath>

namespace relicscan::unfold {

namespace {

constexpr double kTwoPi = 2.0 * M_PI;

} // namespace

Eigen::Vector2d PeerDevelopment::develop(const Eigen::Vector3d &p, double phi, float &d) const
{
	const double r = std::hypot(p.x(), p.y());
	if (method == Method::Cylinder || coneIsCylinder) {
		d = static_cast<float>(r - (method == Method::Cylinder ? cylR : coneA));
		const double radius = method == Method::Cylinder ? cylR : coneA;
		return {radius * phi, p.z() - zLow};
	}
	const double ell = (r * coneB + (p.z() - coneZa)) / coneL;
	const double rr = std::abs(ell);
	const double psi = phi * std::abs(coneB) / coneL;
	d = static_cast<float>((r - (coneA + coneB * p.z())) / coneL);
	if (coneB > 0)
		return {rr * std::sin(psi), rr * std::cos(psi) - coneRhoLow};
	return {rr * std::sin(psi), coneRhoLow - rr * std::cos(psi)};
}

PeerDevelopment fitPeers(const std::vector<Eigen::Vector3d> &P, int rows, int cols, double zLow, Method method)
{
	PeerDevelopment peers;
	peers.method = method;
	peers.zLow = zLow;
	const int stride = cols + 1;
	int count = 0;
	double sz = 0, sr = 0, szz = 0, szr = 0;
	for (int i = 0; i <= rows; i++)
		for (int j = 0; j < cols; j++) {
			const Eigen::Vector3d &p = P[i * stride + j];
			const double r = std::hypot(p.x(), p.y());
			peers.cylR += r;
			count++;
			sz += p.z();
			sr += r;
			szz += p.z() * p.z();
			szr += p.z() * r;
		}
	peers.cylR /= std::max(count, 1);
	const double nn = count, var = szz / nn - (sz / nn) * (sz / nn);
	peers.coneB = var > 1e-9 ? (szr / nn - (sz / nn) * (sr / nn)) / var : 0.0;
	peers.coneA = sr / nn - peers.coneB * sz / nn;
	peers.coneIsCylinder = std::abs(peers.coneB) < 1e-4;
	peers.coneL = std::sqrt(1.0 + peers.coneB * peers.coneB);
	peers.coneZa = peers.coneIsCylinder ? 0.0 : -peers.coneA / peers.coneB;
	peers.coneRhoLow = std::abs(zLow - peers.coneZa) * peers.coneL;
	return peers;
}

GridDevelopment developGrid(const std::vector<Eigen::Vector3d> &P, int rows, int cols, const PeerDevelopment &peers)
{
	GridDevelopment g;
	const int stride = cols + 1;
	g.seam = (cols + 1) / 2;
	g.right.assign(static_cast<size_t>(rows + 1) * stride, Eigen::Vector2d::Zero());
	g.left.assign(static_cast<size_t>(rows + 1) * stride, Eigen::Vector2d::Zero());
	std::vector<double> yRow(rows + 1, 0.0);
	for (int i = 1; i <= rows; i++)
		yRow[i] = yRow[i - 1] + (P[i * stride] - P[(i - 1) * stride]).norm();
	auto &right = g.right, &left = g.left;
	for (int i = 0; i <= rows; i++) {
		if (peers.method == Method::Paper) {
			right[i * stride] = {0.0, yRow[i]};
			for (int j = 0; j < g.seam; j++)
				right[i * stride + j + 1] =
					right[i * stride + j] +
					Eigen::Vector2d((P[i * stride + j + 1] - P[i * stride + j]).norm(), 0.0);
			left[i * stride + cols] = {0.0, yRow[i]};
			for (int j = cols - 1; j >= g.seam; j--)
				left[i * stride + j] =
					left[i * stride + j + 1] -
					Eigen::Vector2d((P[i * stride + j + 1] - P[i * stride + j]).norm(), 0.0);
		} else {
			float dd;
			for (int j = 0; j <= cols; j++) {
				const double phiR = kTwoPi * j / cols;
				right[i * stride + j] = peers.develop(P[i * stride + j], phiR, dd);
				left[i * stride + j] = peers.develop(P[i * stride + j], phiR - kTwoPi, dd);
			}
		}
	}
	return g;
}

} // namespace relicscan::unfold

#include "relicscan/sl/turntable_axis.h"

#include <cmath>
#include <map>

#include <Eigen/Dense>
#include <Eigen/Geometry>

namespace relicscan::sl {

TurntableAxisResult estimateTurntableAxis(const std::vector<AxisObservation> &obs, const BoardSpec &board)
{
	TurntableAxisResult r;
	std::map<int, std::vector<const AxisObservation *>> groups;
	for (const auto &o : obs)
		groups[o.placement].push_back(&o);
	/* Direction. */
	Eigen::Vector3d num = Eigen::Vector3d::Zero();
	double den = 0.0;
	size_t pairs = 0;
	for (const auto &[placement, g] : groups) {
		(void)placement;
		for (size_t i = 0; i < g.size(); ++i)
			for (size_t j = i + 1; j < g.size(); ++j) {
				const double dt = g[j]->turntableRad - g[i]->turntableRad;
				if (std::fabs(dt) < 1e-3)
					continue;
				const Eigen::AngleAxisd aa(g[j]->cameraFromBoard.R * g[i]->cameraFromBoard.R.transpose());
				const Eigen::Vector3d w = aa.axis() * aa.angle();
				num += w * dt;
				den += dt * dt;
				++pairs;
			}
	}
	if (pairs < 2 || den <= 0.0) {
		r.status = {StatusCode::TooFewPoints, "turntable axis: needs at least 3 board poses at different turntable angles"};
		return r;
	}
	const Eigen::Vector3d a = (num / den).normalized();
	/* Centre, with a . c = 0 fixing the free position along the axis. */
	const std::vector<Eigen::Vector3d> corners = board.corners();
	Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
	Eigen::Vector3d Atb = Eigen::Vector3d::Zero();
	auto rows = [&](auto &&fn) {
		for (const auto &[placement, g] : groups) {
			(void)placement;
			for (size_t i = 0; i < g.size(); ++i)
				for (size_t j = i + 1; j < g.size(); ++j) {
					const double dt = g[j]->turntableRad - g[i]->turntableRad;
					if (std::fabs(dt) < 1e-3)
						continue;
					const Eigen::Matrix3d Rot = Eigen::AngleAxisd(dt, a).toRotationMatrix();
					const Eigen::Matrix3d A = Eigen::Matrix3d::Identity() - Rot;
					for (const Eigen::Vector3d &p : corners) {
						const Eigen::Vector3d Xi = g[i]->cameraFromBoard.apply(p);
						const Eigen::Vector3d Xj = g[j]->cameraFromBoard.apply(p);
						fn(A, Rot, Xi, Xj);
					}
				}
		}
	};
	rows([&](const Eigen::Matrix3d &A, const Eigen::Matrix3d &Rot, const Eigen::Vector3d &Xi, const Eigen::Vector3d &Xj) {
		const Eigen::Vector3d b = Xj - Rot * Xi;
		AtA += A.transpose() * A;
		Atb += A.transpose() * b;
	});
	const double scale = AtA.trace();
	AtA += scale * (a * a.transpose());
	const Eigen::Vector3d c = AtA.ldlt().solve(Atb);
	double ss = 0.0;
	size_t n = 0;
	rows([&](const Eigen::Matrix3d &, const Eigen::Matrix3d &Rot, const Eigen::Vector3d &Xi, const Eigen::Vector3d &Xj) {
		ss += (Rot * (Xi - c) + c - Xj).squaredNorm();
		++n;
	});
	r.rmsMm = std::sqrt(ss / std::max<size_t>(n, 1));
	/* The plate: liftMm below the lowest row of corners, along the axis. */
	double h = 0.0;
	size_t m = 0;
	for (const auto &o : obs)
		for (int i = 0; i < board.cols; ++i) {
			const Eigen::Vector3d X = o.cameraFromBoard.apply(corners[static_cast<size_t>(board.rows - 1) * board.cols + i]);
			h += a.dot(X - c);
			++m;
		}
	h /= static_cast<double>(m);
	r.direction = a;
	r.point = c + (h - board.liftMm) * a;
	return r;
}

} // namespace relicscan::sl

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
	/* Every pair of poses of one placement at different turntable angles: fn(first, second, turn). */
	auto forEachPair = [&](auto &&fn) {
		for (const auto &[placement, g] : groups) {
			(void)placement;
			for (size_t i = 0; i < g.size(); ++i)
				for (size_t j = i + 1; j < g.size(); ++j) {
					const double dt = g[j]->turntableRad - g[i]->turntableRad;
					if (std::fabs(dt) >= 1e-3)
						fn(*g[i], *g[j], dt);
				}
		}
	};
	/* Direction. */
	Eigen::Vector3d num = Eigen::Vector3d::Zero();
	double den = 0.0;
	size_t pairs = 0;
	forEachPair([&](const AxisObservation &oi, const AxisObservation &oj, double dt) {
		const Eigen::AngleAxisd aa(oj.cameraFromBoard.R * oi.cameraFromBoard.R.transpose());
		num += aa.axis() * aa.angle() * dt;
		den += dt * dt;
		++pairs;
	});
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
		forEachPair([&](const AxisObservation &oi, const AxisObservation &oj, double dt) {
			const Eigen::Matrix3d Rot = Eigen::AngleAxisd(dt, a).toRotationMatrix();
			const Eigen::Matrix3d A = Eigen::Matrix3d::Identity() - Rot;
			for (const Eigen::Vector3d &p : corners)
				fn(A, Rot, oi.cameraFromBoard.apply(p), oj.cameraFromBoard.apply(p));
		});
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

namespace {

/* Parameter vector: [0..8] fx fy cx cy k1 k2 p1 p2 k3, [9..10] axis direction tilt (about two
 * vectors perpendicular to the initial one), [11..12] axis point offset along those vectors, then
 * per placement a rotation vector and a translation of the board pose at turntable angle 0. */
struct Model {
	Eigen::Vector3d a0, u, v, c0;
	double plateShift = 0.0; // axis point: c + plateShift * a after the fit
	std::vector<int> placementIndex;

	CameraModel camera(const Eigen::VectorXd &x, const CameraModel &base) const
	{
		CameraModel m = base;
		m.fx = x[0];
		m.fy = x[1];
		m.cx = x[2];
		m.cy = x[3];
		for (int i = 0; i < 5; ++i)
			m.dist[i] = x[4 + i];
		return m;
	}
	Eigen::Vector3d axis(const Eigen::VectorXd &x) const { return (a0 + x[9] * u + x[10] * v).normalized(); }
	Eigen::Vector3d point(const Eigen::VectorXd &x) const { return c0 + x[11] * u + x[12] * v; }
	Pose placement(const Eigen::VectorXd &x, int p) const
	{
		const Eigen::Vector3d w = x.segment<3>(13 + 6 * p);
		Pose q;
		const double ang = w.norm();
		q.R = ang > 1e-15 ? Eigen::AngleAxisd(ang, w / ang).toRotationMatrix() : Eigen::Matrix3d::Identity();
		q.t = x.segment<3>(16 + 6 * p);
		return q;
	}
	Pose pose(const Eigen::VectorXd &x, int p, double theta) const
	{
		const Eigen::Vector3d a = axis(x), c = point(x);
		const Eigen::Matrix3d R = Eigen::AngleAxisd(theta, a).toRotationMatrix();
		const Pose P = placement(x, p);
		return {R * P.R, R * (P.t - c) + c};
	}
};

} // namespace

TurntableRefinementResult refineWithTurntable(const CameraModel &camera, const std::vector<AxisObservation> &obs,
					      const std::vector<std::vector<Eigen::Vector2f>> &corners,
					      const TurntableAxisResult &axis, const BoardSpec &board)
{
	TurntableRefinementResult r;
	std::map<int, int> placements;
	for (const auto &o : obs)
		placements.emplace(o.placement, static_cast<int>(placements.size()));
	const int np = static_cast<int>(placements.size());
	Model m;
	m.a0 = axis.direction.normalized();
	m.u = m.a0.unitOrthogonal();
	m.v = m.a0.cross(m.u);
	m.c0 = axis.point;
	const int n = 13 + 6 * np;
	Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
	x[0] = camera.fx;
	x[1] = camera.fy;
	x[2] = camera.cx;
	x[3] = camera.cy;
	for (int i = 0; i < 5; ++i)
		x[4 + i] = camera.dist[i];
	/* Each placement's pose at angle 0 from its first observation, turned back. */
	std::vector<bool> seeded(np, false);
	for (const auto &o : obs) {
		const int p = placements[o.placement];
		if (seeded[p])
			continue;
		seeded[p] = true;
		const Eigen::Matrix3d Rb = Eigen::AngleAxisd(-o.turntableRad, m.a0).toRotationMatrix();
		const Pose P{Rb * o.cameraFromBoard.R, Rb * (o.cameraFromBoard.t - m.c0) + m.c0};
		const Eigen::AngleAxisd aa(P.R);
		x.segment<3>(13 + 6 * p) = aa.axis() * aa.angle();
		x.segment<3>(16 + 6 * p) = P.t;
	}
	const std::vector<Eigen::Vector3d> pts = board.corners();
	size_t rows = 0;
	for (const auto &c : corners)
		rows += 2 * c.size();
	auto residuals = [&](const Eigen::VectorXd &xx, Eigen::VectorXd &res) {
		res.resize(static_cast<Eigen::Index>(rows));
		const CameraModel cm = m.camera(xx, camera);
		Eigen::Index k = 0;
		for (size_t i = 0; i < obs.size(); ++i) {
			const Pose P = m.pose(xx, placements[obs[i].placement], obs[i].turntableRad);
			for (size_t j = 0; j < corners[i].size(); ++j) {
				const Eigen::Vector3d X = P.apply(pts[j]);
				const Eigen::Vector2d e = X.z() > 1e-6 ? cm.project(X) - corners[i][j].cast<double>()
								      : Eigen::Vector2d(1e3, 1e3);
				res[k++] = e.x();
				res[k++] = e.y();
			}
		}
	};
	Eigen::VectorXd res, trial;
	residuals(x, res);
	double cost = res.squaredNorm();
	double lambda = 1e-3;
	Eigen::MatrixXd J(static_cast<Eigen::Index>(rows), n);
	for (int it = 0; it < 50; ++it) {
		for (int p = 0; p < n; ++p) {
			const double h = p < 4 ? 1e-4 : (p < 9 ? 1e-7 : 1e-7 * std::max(1.0, std::fabs(x[p])));
			Eigen::VectorXd xp = x, xm = x;
			xp[p] += h;
			xm[p] -= h;
			Eigen::VectorXd rp, rm;
			residuals(xp, rp);
			residuals(xm, rm);
			J.col(p) = (rp - rm) / (2 * h);
		}
		const Eigen::MatrixXd JtJ = J.transpose() * J;
		const Eigen::VectorXd Jtr = J.transpose() * res;
		bool improved = false;
		for (int tries = 0; tries < 10 && !improved; ++tries) {
			Eigen::MatrixXd A = JtJ;
			A.diagonal() += lambda * JtJ.diagonal();
			const Eigen::VectorXd dx = A.ldlt().solve(-Jtr);
			const Eigen::VectorXd xn = x + dx;
			residuals(xn, trial);
			const double c = trial.squaredNorm();
			if (c < cost) {
				const double rel = (cost - c) / cost;
				x = xn;
				res = trial;
				cost = c;
				lambda = std::max(lambda / 10, 1e-9);
				improved = true;
				if (rel < 1e-10)
					it = 1000;
			} else {
				lambda *= 10;
			}
		}
		if (!improved)
			break;
	}
	r.camera = m.camera(x, camera);
	r.rmsPx = std::sqrt(cost / (static_cast<double>(rows) / 2));
	for (const auto &o : obs)
		r.cameraFromBoard.push_back(m.pose(x, placements[o.placement], o.turntableRad));
	/* The axis point on the plate, as estimateTurntableAxis() puts it, from the refined poses. */
	std::vector<AxisObservation> refined = obs;
	for (size_t i = 0; i < refined.size(); ++i)
		refined[i].cameraFromBoard = r.cameraFromBoard[i];
	r.axis = estimateTurntableAxis(refined, board);
	r.axis.direction = m.axis(x);
	r.status = r.axis.status;
	return r;
}

} // namespace relicscan::sl

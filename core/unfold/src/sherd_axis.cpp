#include "relicscan/unfold/sherd_axis.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <random>
#include <tuple>
#include <utility>

#include <Eigen/Dense>
#include <opencv2/core/utility.hpp>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "relicscan/common/log.h"
#include "relicscan/unfold/axis_estimation.h"
#include "relicscan/unfold/sherd_faces.h"
#include "robust.h"

namespace relicscan::unfold
{

namespace
{

constexpr double kDeg = M_PI / 180.0;

/* Tukey's biweight of a residual at the given scale (c = 4.685 sigma). */
inline double tukey(double residual, double sigma)
{
	const double c = 4.685 * std::max(sigma, 1e-9), t = residual / c;
	return std::abs(t) >= 1.0 ? 0.0 : (1.0 - t * t) * (1.0 - t * t);
}

/* The Moore-Penrose inverse of a symmetric positive semi-definite 3 x 3 matrix. */
Eigen::Matrix3d pseudoInverse(const Eigen::Matrix3d &m)
{
	Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(m);
	const double top = std::max(eig.eigenvalues().maxCoeff(), 1e-300);
	Eigen::Vector3d inv = Eigen::Vector3d::Zero();
	for (int k = 0; k < 3; k++)
		if (eig.eigenvalues()(k) > 1e-9 * top)
			inv(k) = 1.0 / eig.eigenvalues()(k);
	return eig.eigenvectors() * inv.asDiagonal() * eig.eigenvectors().transpose();
}

/* The four uniform cubic B-spline basis functions at t (in spans) and the first one's index. */
inline int cubicBasis(double t, int spans, double b[4])
{
	const int span = std::clamp(static_cast<int>(t), 0, spans - 1);
	const double u = std::clamp(t - span, 0.0, 1.0), u2 = u * u, u3 = u2 * u, s = 1.0 - u;
	b[0] = s * s * s / 6.0;
	b[1] = (3 * u3 - 6 * u2 + 4) / 6.0;
	b[2] = (-3 * u3 + 3 * u2 + 3 * u + 1) / 6.0;
	b[3] = u3 / 6.0;
	return span;
}

/* The refinement: the axis (o, d) moved by (ax, ay) in direction and (sx, sy) in position across
 * it, each face's profile refitted as v(u) in its own frame of the half-plane, the residuals the
 * points' distances v - v(u) weighted by sqrt(w). */
struct ProfileFrame {
	Eigen::Vector2d centre = Eigen::Vector2d::Zero();
	Eigen::Vector2d u = Eigen::Vector2d::UnitY(), v = Eigen::Vector2d::UnitX();
	double u0 = 0.0, u1 = 1.0;
};

class ProfileFit
{
    public:
	ProfileFit(const std::vector<Eigen::Vector3d> &points, const std::vector<uint8_t> &face,
	    const std::array<int, 2> &spans)
	    : points_(points)
	    , face_(face)
	    , spans_(spans)
	{
	}

	Eigen::Vector3d origin;
	Eigen::Vector3d direction;
	std::vector<double> weights; // per point (0: left out)

	/* Sets the faces' frames at the current axis. */
	void setFrames()
	{
		for (int f = 0; f < 2; f++) {
			std::vector<Eigen::Vector2d> q = halfPlane(f, weights);
			present_[f] = q.size() >= 30;
			if (present_[f])
				frames_[f] = frameOf(q);
		}
	}

	/* The points of face f with a weight, in the half-plane (r, z) of the current axis. */
	std::vector<Eigen::Vector2d> halfPlane(int f, const std::vector<double> &w) const
	{
		std::vector<Eigen::Vector2d> q;
		const Eigen::Matrix3d R = alignedFrame(direction);
		for (size_t i = 0; i < points_.size(); i++)
			if (face_[i] == f && w[i] > 0.0) {
				const Eigen::Vector3d a = R * (points_[i] - origin);
				q.emplace_back(a.head<2>().norm(), a.z());
			}
		return q;
	}

	/* A face's frame: its points' principal directions in the half-plane, the profile's
	 * parameter u along the first over the points' extent (and 5 % more each way). */
	static ProfileFrame frameOf(const std::vector<Eigen::Vector2d> &q)
	{
		ProfileFrame fr;
		Eigen::Vector2d c = Eigen::Vector2d::Zero();
		for (const auto &p : q)
			c += p;
		c /= static_cast<double>(q.size());
		Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
		for (const auto &p : q)
			cov += (p - c) * (p - c).transpose();
		Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
		fr.centre = c;
		fr.u = eig.eigenvectors().col(1);
		fr.v = eig.eigenvectors().col(0);
		std::vector<double> us(q.size());
		for (size_t k = 0; k < q.size(); k++)
			us[k] = (q[k] - c).dot(fr.u);
		std::sort(us.begin(), us.end());
		const double lo = us[us.size() / 200], hi = us[us.size() - 1 - us.size() / 200];
		fr.u0 = lo - 0.05 * (hi - lo);
		fr.u1 = hi + 0.05 * (hi - lo);
		if (!(fr.u1 > fr.u0 + 1e-6))
			fr.u1 = fr.u0 + 1.0;
		return fr;
	}

	/* Each face's spans (exterior, interior). */
	void setSpans(const std::array<int, 2> &spans) { spans_ = spans; }
	const std::array<int, 2> &spans() const { return spans_; }

	/* The weighted residuals at the axis moved by x. */
	void residuals(const Eigen::Vector4d &x, Eigen::VectorXd &res) const
	{
		const Eigen::Matrix3d R0 = alignedFrame(direction);
		const Eigen::Vector3d e1 = R0.row(0).transpose(), e2 = R0.row(1).transpose();
		const Eigen::Vector3d d = (direction + x(0) * e1 + x(1) * e2).normalized();
		const Eigen::Vector3d o = origin + x(2) * e1 + x(3) * e2;
		const Eigen::Matrix3d R = alignedFrame(d);
		res.setZero(static_cast<Eigen::Index>(points_.size()));
		for (int f = 0; f < 2; f++) {
			if (!present_[f])
				continue;
			const int spans = spans_[f], nc = spans + 3;
			const ProfileFrame &fr = frames_[f];
			Eigen::MatrixXd A = Eigen::MatrixXd::Zero(nc, nc);
			Eigen::VectorXd b = Eigen::VectorXd::Zero(nc);
			thread_local std::vector<std::array<double, 4>> basis;
			thread_local std::vector<int> first;
			thread_local std::vector<double> vs;
			basis.resize(points_.size());
			first.assign(points_.size(), -1);
			vs.resize(points_.size());
			for (size_t i = 0; i < points_.size(); i++) {
				if (face_[i] != f || weights[i] <= 0.0)
					continue;
				const Eigen::Vector3d a = R * (points_[i] - o);
				const Eigen::Vector2d q
				    = Eigen::Vector2d(a.head<2>().norm(), a.z()) - fr.centre;
				const double t = (q.dot(fr.u) - fr.u0) / (fr.u1 - fr.u0) * spans;
				double bb[4];
				const int s = cubicBasis(t, spans, bb);
				first[i] = s;
				vs[i] = q.dot(fr.v);
				for (int p = 0; p < 4; p++) {
					basis[i][p] = bb[p];
					b(s + p) += weights[i] * bb[p] * vs[i];
					for (int r = 0; r < 4; r++)
						A(s + p, s + r) += weights[i] * bb[p] * bb[r];
				}
			}
			/* A small pull towards a straight line keeps spans with few points in
			 * place. */
			const double ridge = 1e-6 * std::max(A.diagonal().maxCoeff(), 1.0);
			for (int k = 1; k + 1 < nc; k++) {
				A(k - 1, k - 1) += ridge;
				A(k, k) += 4 * ridge;
				A(k + 1, k + 1) += ridge;
				A(k - 1, k) -= 2 * ridge;
				A(k, k - 1) -= 2 * ridge;
				A(k, k + 1) -= 2 * ridge;
				A(k + 1, k) -= 2 * ridge;
				A(k - 1, k + 1) += ridge;
				A(k + 1, k - 1) += ridge;
			}
			const Eigen::VectorXd c = A.ldlt().solve(b);
			for (size_t i = 0; i < points_.size(); i++) {
				if (first[i] < 0)
					continue;
				double fit = 0.0;
				for (int p = 0; p < 4; p++)
					fit += basis[i][p] * c(first[i] + p);
				res(static_cast<Eigen::Index>(i))
				    = std::sqrt(weights[i]) * (vs[i] - fit);
			}
		}
	}

	/* Gauss-Newton steps over the axis' four degrees of freedom; the robust weights are taken
	 * from `base` (bootstrap multiplicities) times Tukey's of the last residuals. */
	void refine(int iterations, const std::vector<double> &base)
	{
		bool bigStep = false;
		for (int it = 0; it < iterations; it++) {
			/* The robust weights: Tukey's of each point's residual with every point of
			 * `base` in the fit (so that a point left out can come back). */
			weights = base;
			/* The faces' frames and knots follow the axis while it moves far, then stay
			 * as they are (moving them with every small step moves the optimum: the
			 * steps would creep). */
			if (it == 0 || bigStep)
				setFrames();
			Eigen::VectorXd r0;
			residuals(Eigen::Vector4d::Zero(), r0);
			std::vector<double> raw;
			raw.reserve(points_.size());
			for (size_t i = 0; i < points_.size(); i++)
				if (base[i] > 0.0)
					raw.push_back(
					    r0(static_cast<Eigen::Index>(i)) / std::sqrt(base[i]));
			scale = robustScale(raw);
			for (size_t i = 0; i < points_.size(); i++)
				if (base[i] > 0.0)
					weights[i] = base[i]
					    * tukey(r0(static_cast<Eigen::Index>(i))
						    / std::sqrt(base[i]),
						scale);
			residuals(Eigen::Vector4d::Zero(), r0);
			const double cost0 = r0.squaredNorm();
			Eigen::MatrixXd J(r0.size(), 4);
			const double h[4] = {1e-5, 1e-5, 1e-3, 1e-3};
			for (int k = 0; k < 4; k++) {
				Eigen::Vector4d x = Eigen::Vector4d::Zero();
				x(k) = h[k];
				Eigen::VectorXd rk;
				residuals(x, rk);
				J.col(k) = (rk - r0) / h[k];
			}
			Eigen::Matrix4d JtJ = J.transpose() * J;
			if (positionOnly) {
				/* The direction held: its two steps pinned to 0. */
				J.col(0).setZero();
				J.col(1).setZero();
				JtJ = J.transpose() * J;
				JtJ(0, 0) = JtJ(1, 1) = 1.0;
			}
			lastJtJ = JtJ;
			lastCost = cost0;
			lastCount = 0;
			for (double w : weights)
				lastCount += w > 0.0;
			Eigen::Vector4d step
			    = -(JtJ + 1e-9 * Eigen::Matrix4d::Identity() * JtJ.trace())
				   .ldlt()
				   .solve(J.transpose() * r0);
			/* Halve the step until the cost falls. */
			bool moved = false;
			for (int halving = 0; halving < 6 && !moved; halving++) {
				Eigen::VectorXd r1;
				residuals(step, r1);
				if (r1.squaredNorm() < cost0) {
					apply(step);
					moved = true;
					bigStep = std::hypot(step(0), step(1)) > 0.05 * kDeg
					    || std::hypot(step(2), step(3)) > 0.05;
				} else {
					step *= 0.5;
				}
			}
			if (!moved
			    || (std::abs(step(0)) + std::abs(step(1)) < 1e-7
				&& std::abs(step(2)) + std::abs(step(3)) < 1e-5))
				break;
		}
	}

	void apply(const Eigen::Vector4d &x)
	{
		const Eigen::Matrix3d R0 = alignedFrame(direction);
		const Eigen::Vector3d e1 = R0.row(0).transpose(), e2 = R0.row(1).transpose();
		direction = (direction + x(0) * e1 + x(1) * e2).normalized();
		origin = origin + x(2) * e1 + x(3) * e2;
	}

	bool positionOnly = false; // refine moves the axis across itself only
	double scale = 0.0;
	double lastCost = 0.0;
	size_t lastCount = 0;
	Eigen::Matrix4d lastJtJ = Eigen::Matrix4d::Zero();

    private:
	const std::vector<Eigen::Vector3d> &points_;
	const std::vector<uint8_t> &face_;
	std::array<int, 2> spans_;
	ProfileFrame frames_[2];
	bool present_[2] = {false, false};
};

/* A face's profile v(t) as a least squares cubic B-spline of `spans` uniform spans over t in
 * [0, 1], by the points with a weight, with the refinement's small pull towards a straight line:
 * its spans + 3 coefficients. */
Eigen::VectorXd fitProfileSpline(const std::vector<double> &t, const std::vector<double> &v,
    const std::vector<double> &w, int spans)
{
	const int nc = spans + 3;
	Eigen::MatrixXd A = Eigen::MatrixXd::Zero(nc, nc);
	Eigen::VectorXd b = Eigen::VectorXd::Zero(nc);
	for (size_t i = 0; i < t.size(); i++) {
		if (w[i] <= 0.0)
			continue;
		double bb[4];
		const int s = cubicBasis(t[i] * spans, spans, bb);
		for (int p = 0; p < 4; p++) {
			b(s + p) += w[i] * bb[p] * v[i];
			for (int r = 0; r < 4; r++)
				A(s + p, s + r) += w[i] * bb[p] * bb[r];
		}
	}
	const double ridge = 1e-6 * std::max(A.diagonal().maxCoeff(), 1.0);
	for (int k = 1; k + 1 < nc; k++) {
		const int idx[3] = {k - 1, k, k + 1};
		const double c[3] = {1.0, -2.0, 1.0};
		for (int a = 0; a < 3; a++)
			for (int e = 0; e < 3; e++)
				A(idx[a], idx[e]) += ridge * c[a] * c[e];
	}
	return A.ldlt().solve(b);
}

inline double evalProfileSpline(const Eigen::VectorXd &c, double t, int spans)
{
	double bb[4];
	const int s = cubicBasis(t * spans, spans, bb);
	return bb[0] * c(s) + bb[1] * c(s + 1) + bb[2] * c(s + 2) + bb[3] * c(s + 3);
}

/* Tukey's biweight loss of a residual at the given scale (c = 4.685 sigma): r^2 / 2 near 0,
 * c^2 / 6 beyond c. */
inline double tukeyLoss(double residual, double sigma)
{
	const double c = 4.685 * std::max(sigma, 1e-9), t = residual / c;
	if (std::abs(t) >= 1.0)
		return c * c / 6.0;
	const double s = 1.0 - t * t;
	return c * c / 6.0 * (1.0 - s * s * s);
}

/* Angles about their circular mean (from the sums of their cosines and sines), in (-pi, pi];
 * their least and largest. */
std::pair<double, double> recentreAngles(std::vector<double> &theta, double sumCos, double sumSin)
{
	const double mid = std::atan2(sumSin, sumCos);
	double lo = 1e9, hi = -1e9;
	for (double &t : theta) {
		t = std::remainder(t - mid, 2.0 * M_PI);
		lo = std::min(lo, t);
		hi = std::max(hi, t);
	}
	return {lo, hi};
}

/* How well profiles of each number of spans in `choices` (ascending) predict each face about the
 * axis (o, d), by cross-validation across the arc: a surface of revolution has the same profile
 * at every angle, so more spans predict the angles they were not fitted on better only where the
 * profile's shape asks for them (a carination's bend); a decoration that is not the same all
 * round, or the noise, they fit on the angles they were fitted on only. The points of each face
 * in 10 sectors of the arc, 5 folds of two sectors 5 apart; each fold's profile fitted without
 * it (Tukey-reweighted once), its loss Tukey's on the fold's points at the scale of the most
 * flexible profile's fit over all the points. A face with too few points keeps the first. */
struct SpanChoice {
	std::array<int, 2> spans = {0, 0}; // the least loss's
	std::array<double, 2> excess = {1.0, 1.0}; // the fewest spans' loss over the least
	std::array<std::vector<double>, 2> loss; // per choice: the cross-validated loss, mm^2
};

SpanChoice chooseSpans(const std::vector<Eigen::Vector3d> &p, const std::vector<uint8_t> &face,
    const Eigen::Vector3d &o, const Eigen::Vector3d &d, const std::vector<int> &choices)
{
	constexpr int kSectors = 10, kFolds = 5;
	SpanChoice out;
	const Eigen::Matrix3d R = alignedFrame(d);
	for (int f = 0; f < 2; f++) {
		out.spans[f] = choices.front();
		std::vector<Eigen::Vector2d> q;
		std::vector<double> theta;
		double sc = 0.0, ss = 0.0;
		for (size_t i = 0; i < p.size(); i++)
			if (face[i] == f) {
				const Eigen::Vector3d a = R * (p[i] - o);
				q.emplace_back(a.head<2>().norm(), a.z());
				theta.push_back(std::atan2(a.y(), a.x()));
				sc += std::cos(theta.back());
				ss += std::sin(theta.back());
			}
		if (q.size() < 30 * kFolds || choices.size() < 2)
			continue;
		const ProfileFrame fr = ProfileFit::frameOf(q);
		const size_t n = q.size();
		std::vector<double> t(n), v(n);
		std::vector<int> fold(n);
		const auto [tMin, tMax] = recentreAngles(theta, sc, ss);
		for (size_t k = 0; k < n; k++) {
			const Eigen::Vector2d qc = q[k] - fr.centre;
			t[k] = (qc.dot(fr.u) - fr.u0) / (fr.u1 - fr.u0);
			v[k] = qc.dot(fr.v);
		}
		for (size_t k = 0; k < n; k++)
			fold[k] = std::clamp(static_cast<int>((theta[k] - tMin)
						 / std::max(tMax - tMin, 1e-9) * kSectors),
				      0, kSectors - 1)
			    % kFolds;
		/* The scale: the most flexible profile's robust scatter over all the points. */
		const std::vector<double> all(n, 1.0);
		double sigma;
		{
			const Eigen::VectorXd c = fitProfileSpline(t, v, all, choices.back());
			std::vector<double> r(n);
			for (size_t k = 0; k < n; k++)
				r[k] = v[k] - evalProfileSpline(c, t[k], choices.back());
			sigma = robustScale(r);
		}
		/* Per choice and fold, the fold's mean loss. */
		const size_t nChoices = choices.size();
		std::vector<std::array<double, kFolds>> foldLoss(nChoices);
		const int jobs = static_cast<int>(nChoices * kFolds);
		cv::parallel_for_(cv::Range(0, jobs), [&](const cv::Range &range) {
			std::vector<double> w(n);
			for (int job = range.start; job < range.end; job++) {
				const int ci = job / kFolds, k = job % kFolds, spans = choices[ci];
				for (size_t i = 0; i < n; i++)
					w[i] = fold[i] == k ? 0.0 : 1.0;
				Eigen::VectorXd c = fitProfileSpline(t, v, w, spans);
				for (size_t i = 0; i < n; i++)
					if (fold[i] != k)
						w[i] = tukey(
						    v[i] - evalProfileSpline(c, t[i], spans),
						    sigma);
				c = fitProfileSpline(t, v, w, spans);
				double sum = 0.0;
				size_t count = 0;
				for (size_t i = 0; i < n; i++)
					if (fold[i] == k) {
						sum += tukeyLoss(
						    v[i] - evalProfileSpline(c, t[i], spans),
						    sigma);
						count++;
					}
				foldLoss[ci][k] = count ? sum / count : 0.0;
			}
		});
		std::vector<double> &loss = out.loss[f];
		loss.assign(nChoices, 0.0);
		size_t best = 0;
		for (size_t ci = 0; ci < nChoices; ci++) {
			for (int k = 0; k < kFolds; k++)
				loss[ci] += foldLoss[ci][k] / kFolds;
			if (loss[ci] < loss[best])
				best = ci;
		}
		out.spans[f] = choices[best];
		out.excess[f] = loss[0] / std::max(loss[best], 1e-300);
	}
	return out;
}

/* The spans a face's profile may take: profileSpans, then half as many again each step up to
 * maxProfileSpans. */
std::vector<int> spanChoices(const SherdAxisOptions &options)
{
	std::vector<int> out = {std::max(1, options.profileSpans)};
	for (;;) {
		const int next = static_cast<int>(std::lround(1.5 * out.back()));
		if (next > options.maxProfileSpans || next <= out.back())
			break;
		out.push_back(next);
	}
	return out;
}

/* The point of the line (o, d) in the plane through c across `reference`. */
Eigen::Vector3d pointInPlane(const Eigen::Vector3d &o, const Eigen::Vector3d &d,
    const Eigen::Vector3d &c, const Eigen::Vector3d &reference)
{
	const double den = d.dot(reference);
	return std::abs(den) > 1e-12 ? Eigen::Vector3d(o + ((c - o).dot(reference) / den) * d) : o;
}

/* Which points lie on a face of the wall rather than on a break: a point's normal along the
 * dominant normal of the points about it (the exterior's and the interior's are parallel, a
 * break's across them), over 3 x 3 x 3 cells of `cellMm`. Needs no axis. */
std::vector<uint8_t> wallFacePoints(const std::vector<Eigen::Vector3d> &p,
    const std::vector<Eigen::Vector3d> &n, double cellMm, double faceCos)
{
	Eigen::Vector3d lo = p[0], hi = p[0];
	for (const auto &q : p) {
		lo = lo.cwiseMin(q);
		hi = hi.cwiseMax(q);
	}
	const Eigen::Vector3i dims
	    = (((hi - lo) / cellMm).array().floor().cast<int>() + 1).matrix();
	const size_t cells = static_cast<size_t>(dims.x()) * dims.y() * dims.z();
	std::vector<uint8_t> face(p.size(), 1);
	if (cells > 8000000)
		return face;
	std::vector<Eigen::Matrix3d> tensor(cells, Eigen::Matrix3d::Zero());
	auto cellOf = [&](const Eigen::Vector3d &q) {
		const Eigen::Vector3i c = ((q - lo) / cellMm)
					      .array()
					      .floor()
					      .cast<int>()
					      .matrix()
					      .cwiseMax(0)
					      .cwiseMin(dims - Eigen::Vector3i::Ones());
		return c;
	};
	for (size_t i = 0; i < p.size(); i++) {
		const Eigen::Vector3i c = cellOf(p[i]);
		tensor[(static_cast<size_t>(c.z()) * dims.y() + c.y()) * dims.x() + c.x()]
		    += n[i] * n[i].transpose();
	}
	for (size_t i = 0; i < p.size(); i++) {
		const Eigen::Vector3i c = cellOf(p[i]);
		Eigen::Matrix3d t = Eigen::Matrix3d::Zero();
		for (int dz = -1; dz <= 1; dz++)
			for (int dy = -1; dy <= 1; dy++)
				for (int dx = -1; dx <= 1; dx++) {
					const Eigen::Vector3i k = c + Eigen::Vector3i(dx, dy, dz);
					if ((k.array() >= 0).all()
					    && (k.array() < dims.array()).all())
						t += tensor[(static_cast<size_t>(k.z()) * dims.y()
								+ k.y())
							* dims.x()
						    + k.x()];
				}
		Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(t);
		face[i] = std::abs(eig.eigenvectors().col(2).dot(n[i])) >= faceCos;
	}
	return face;
}

/* The level ends of a fragment about the axis (o, d): per end (the top and the bottom along the
 * axis), the points within a band of each angle bin's farthest, when they lie in one plane
 * within `flatMm` whose normal is within `gateDeg` of the axis. A rim's lip is a level circle; a
 * break is not level, and a rough one not flat. */
struct LevelEnd {
	std::vector<size_t> points;
	Eigen::Vector3d normal = Eigen::Vector3d::UnitZ(); // of its plane, along d
	double scatterMm = 0.0; // about the plane
	double tiltDeg = 0.0; // of the plane from d
	double sdDeg = 0.0; // of the plane's normal
	int bins = 0; // the angle bins it spans
};

std::vector<LevelEnd> findLevelEndsOnce(const std::vector<Eigen::Vector3d> &p,
    const Eigen::Vector3d &o, const Eigen::Vector3d &d, double bandMm, double flatMm,
    double gateDeg)
{
	std::vector<LevelEnd> out;
	const size_t n = p.size();
	const Eigen::Matrix3d R = alignedFrame(d);
	std::vector<double> theta(n), h(n);
	double sc = 0.0, ss = 0.0;
	for (size_t k = 0; k < n; k++) {
		const Eigen::Vector3d a = R * (p[k] - o);
		theta[k] = std::atan2(a.y(), a.x());
		h[k] = a.z();
		sc += std::cos(theta[k]);
		ss += std::sin(theta[k]);
	}
	const auto [tMin, tMax] = recentreAngles(theta, sc, ss);
	/* Bins of about 2 degrees; the first and the last (the arc's broken ends) are left out. */
	const int bins = std::clamp(static_cast<int>((tMax - tMin) / kDeg / 2.0), 4, 90);
	auto binOf = [&](double t) {
		return std::clamp(static_cast<int>((t - tMin) / std::max(tMax - tMin, 1e-9) * bins),
		    0, bins - 1);
	};
	for (double sign : {1.0, -1.0}) {
		std::vector<double> first(bins, -1e300), second(bins, -1e300);
		for (size_t k = 0; k < n; k++) {
			const int b = binOf(theta[k]);
			const double v = sign * h[k];
			if (v > first[b]) {
				second[b] = first[b];
				first[b] = v;
			} else if (v > second[b])
				second[b] = v;
		}
		std::vector<size_t> group;
		int used = 0;
		std::vector<uint8_t> hit(bins, 0);
		for (size_t k = 0; k < n; k++) {
			const int b = binOf(theta[k]);
			if (b == 0 || b == bins - 1 || second[b] < -1e299
			    || sign * h[k] < second[b] - bandMm)
				continue;
			group.push_back(k);
			used += !hit[b];
			hit[b] = 1;
		}
		if (used < std::max(4, (bins - 2) * 3 / 4) || group.size() < 12)
			continue;
		/* The plane through them, and their scatter about it. */
		Eigen::Vector3d c = Eigen::Vector3d::Zero();
		for (size_t k : group)
			c += p[k];
		c /= static_cast<double>(group.size());
		Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
		for (size_t k : group)
			cov += (p[k] - c) * (p[k] - c).transpose();
		Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
		Eigen::Vector3d normal = eig.eigenvectors().col(0);
		if (normal.dot(d) < 0.0)
			normal = -normal;
		std::vector<double> dist;
		for (size_t k : group)
			dist.push_back(normal.dot(p[k] - c));
		const double scatter = robustScale(dist);
		const double tilt = std::acos(std::min(1.0, std::abs(normal.dot(d)))) / kDeg;
		/* The plane must span the arc (not a line along it: its normal would be free). */
		if (!(eig.eigenvalues()(1) > 25.0 * eig.eigenvalues()(0)) || scatter > flatMm
		    || tilt > gateDeg)
			continue;
		/* The normal's sd: the plane's tilt about each of its axes, sigma / sqrt(sum of
		 * squares), with the points of one bin counted as one (a lip's unevenness runs
		 * along it). */
		const double perBin = static_cast<double>(group.size()) / used;
		const double var = scatter * scatter * perBin
		    * (1.0 / std::max(eig.eigenvalues()(1), 1e-12)
			+ 1.0 / std::max(eig.eigenvalues()(2), 1e-12));
		LevelEnd e;
		e.points = std::move(group);
		e.normal = normal;
		e.scatterMm = scatter;
		e.tiltDeg = tilt;
		e.sdDeg = std::sqrt(var) / kDeg;
		e.bins = used;
		out.push_back(std::move(e));
	}
	return out;
}

/* The level ends, chosen again about each one's own plane until the choice settles (about an
 * axis tilted from the lip, a band of height takes one side of a thick lip's edge and the wall
 * below it); an end keeps its side of the sample's centroid c along the axis. */
std::vector<LevelEnd> findLevelEnds(const std::vector<Eigen::Vector3d> &p, const Eigen::Vector3d &c,
    const Eigen::Vector3d &o, const Eigen::Vector3d &d, double bandMm, double flatMm, double gateDeg)
{
	auto side = [&](const LevelEnd &e) { return (p[e.points[0]] - c).dot(d) > 0.0; };
	std::vector<LevelEnd> out;
	for (LevelEnd cur : findLevelEndsOnce(p, o, d, bandMm, 1e9, gateDeg)) {
		bool ok = true;
		for (int it = 0; it < 3 && ok; it++) {
			ok = false;
			for (LevelEnd &again : findLevelEndsOnce(p, o, cur.normal, bandMm, 1e9, 90.0))
				if (side(again) == side(cur)) {
					again.tiltDeg
					    = std::acos(std::min(1.0, std::abs(again.normal.dot(d)))) / kDeg;
					cur = std::move(again);
					ok = true;
					break;
				}
		}
		if (ok && cur.scatterMm <= flatMm && cur.tiltDeg <= gateDeg)
			out.push_back(std::move(cur));
	}
	return out;
}

} // namespace

LineComplexAxis fitLineComplexAxis(const std::vector<Eigen::Vector3d> &points,
    const std::vector<Eigen::Vector3d> &normals, const std::vector<double> &weights)
{
	LineComplexAxis out;
	const size_t n = std::min(points.size(), normals.size());
	if (n < 6)
		return out;
	std::vector<double> w(n, 1.0);
	for (size_t i = 0; i < n; i++) {
		if (!weights.empty())
			w[i] = weights[i];
		if (!(normals[i].norm() > 0.5))
			w[i] = 0.0;
	}
	double sw = 0.0;
	Eigen::Vector3d g = Eigen::Vector3d::Zero();
	for (size_t i = 0; i < n; i++) {
		g += w[i] * points[i];
		sw += w[i];
	}
	if (!(sw > 0.0))
		return out;
	g /= sw;
	Eigen::Vector3d c = Eigen::Vector3d::UnitZ(), cbar = Eigen::Vector3d::Zero();
	std::vector<double> iw = w;
	for (int it = 0; it < 8; it++) {
		Eigen::Matrix3d A = Eigen::Matrix3d::Zero(), B = Eigen::Matrix3d::Zero(),
				C = Eigen::Matrix3d::Zero();
		for (size_t i = 0; i < n; i++) {
			if (iw[i] <= 0.0)
				continue;
			const Eigen::Vector3d p = points[i] - g, &nn = normals[i];
			const Eigen::Vector3d m = p.cross(nn);
			A += iw[i] * m * m.transpose();
			B += iw[i] * m * nn.transpose();
			C += iw[i] * nn * nn.transpose();
		}
		Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> ceig(C);
		/* Normals all parallel (a flat piece) leave the axis free. */
		if (!(ceig.eigenvalues()(1) > 1e-4 * ceig.eigenvalues()(2)))
			return out;
		const Eigen::Matrix3d Cp = pseudoInverse(C);
		const Eigen::Matrix3d S = A - B * Cp * B.transpose();
		Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> seig(S);
		c = seig.eigenvectors().col(0).normalized();
		cbar = -Cp * B.transpose() * c;
		/* Every eigenvector of the first (least squares) and the last (robust) iteration is
		 * a candidate: a patch near a sphere's leaves the smallest one ill-determined. */
		if (it == 0 || it == 7)
			for (int k = 0; k < 3; k++) {
				const Eigen::Vector3d ck = seig.eigenvectors().col(k).normalized();
				const Eigen::Vector3d cbk = -Cp * B.transpose() * ck;
				out.candidates.push_back({g + ck.cross(cbk), ck});
			}
		/* Reweight by the moment of each normal line about the axis (mm). */
		std::vector<double> res;
		res.reserve(n);
		std::vector<double> all(n, 0.0);
		for (size_t i = 0; i < n; i++) {
			if (w[i] <= 0.0)
				continue;
			const Eigen::Vector3d p = points[i] - g;
			all[i] = c.dot(p.cross(normals[i])) + cbar.dot(normals[i]);
			res.push_back(all[i]);
		}
		const double sigma = robustScale(res);
		for (size_t i = 0; i < n; i++)
			iw[i] = w[i] * tukey(all[i], sigma);
	}
	out.ok = c.allFinite() && cbar.allFinite();
	out.direction = c;
	out.pitchMm = c.dot(cbar);
	out.point = g + c.cross(cbar);
	return out;
}

namespace
{

const char *const kRefuse = "give it with --axis X,Y,Z,DX,DY,DZ";

/* The sample of the fit: points (with a normal, when given), evenly through the cloud's order;
 * without normals, each sample point's from the plane through the cloud's points within
 * normalRadiusMm (a wide patch: the line complex needs normals good to a fraction of a degree,
 * which a few neighbours' plane is not on a noisy scan). */
struct Sample {
	Status status;
	std::vector<Eigen::Vector3d> p, n;
};

Sample sampleWithNormals(const std::vector<Eigen::Vector3f> &points,
    const std::vector<Eigen::Vector3f> &normals, const SherdAxisOptions &options)
{
	Sample out;
	if (!normals.empty() && normals.size() != points.size()) {
		out.status = {StatusCode::InvalidArgument,
		    "the fragment's axis needs one normal per point, or none"};
		return out;
	}
	std::vector<size_t> usable;
	for (size_t i = 0; i < points.size(); i++)
		if (points[i].allFinite() && (normals.empty() || normals[i].norm() > 0.5f))
			usable.push_back(i);
	if (usable.size() < 100) {
		out.status = {StatusCode::TooFewPoints,
		    "too few points to find the fragment's axis: " + std::to_string(usable.size())
			+ " (at least 100 needed)"};
		return out;
	}
	const size_t want = std::min(usable.size(), std::max<size_t>(options.samplePoints, 100));
	out.p.resize(want);
	out.n.resize(want);
	for (size_t k = 0; k < want; k++) {
		const size_t i = usable[k * usable.size() / want];
		out.p[k] = points[i].cast<double>();
		if (!normals.empty())
			out.n[k] = normals[i].cast<double>().normalized();
	}
	if (!normals.empty())
		return out;
	/* Over at most kTreePoints of the cloud: enough neighbours within the radius for a plane,
	 * and the tree and its searches stay cheap on a dense scan. */
	constexpr size_t kTreePoints = 40000;
	const size_t treeSize = std::min(usable.size(), kTreePoints);
	pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
	cloud->resize(treeSize);
	for (size_t k = 0; k < treeSize; k++) {
		const Eigen::Vector3f &q = points[usable[k * usable.size() / treeSize]];
		(*cloud)[k] = pcl::PointXYZ(q.x(), q.y(), q.z());
	}
	pcl::KdTreeFLANN<pcl::PointXYZ> tree;
	tree.setInputCloud(cloud);
	/* On all cores: each sample point's plane is its own. */
	cv::parallel_for_(cv::Range(0, static_cast<int>(want)), [&](const cv::Range &range) {
		std::vector<int> idx;
		std::vector<float> dist;
		for (int k = range.start; k < range.end; k++) {
			out.n[k].setZero();
			const pcl::PointXYZ q(static_cast<float>(out.p[k].x()),
			    static_cast<float>(out.p[k].y()), static_cast<float>(out.p[k].z()));
			if (tree.radiusSearch(
				q, static_cast<float>(options.normalRadiusMm), idx, dist, 2000)
			    < 6)
				continue;
			Eigen::Vector3d c = Eigen::Vector3d::Zero();
			for (int j : idx)
				c += (*cloud)[j].getVector3fMap().cast<double>();
			c /= static_cast<double>(idx.size());
			Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
			for (int j : idx) {
				const Eigen::Vector3d v = (*cloud)[j].getVector3fMap().cast<double>() - c;
				cov += v * v.transpose();
			}
			Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
			out.n[k] = eig.eigenvectors().col(0).normalized();
		}
	});
	return out;
}

/* Rounds of: the faces about the axis at hand, then the axis with their profiles. */
class FaceRefiner
{
    public:
	FaceRefiner(const std::vector<Eigen::Vector3d> &p, const std::vector<Eigen::Vector3d> &n,
	    const std::array<int, 2> &spans)
	    : face(p.size(), 0)
	    , fit(p, face, spans)
	    , pf_(p.size())
	    , nf_(p.size())
	    , base_(p.size(), 1.0)
	{
		for (size_t k = 0; k < p.size(); k++) {
			pf_[k] = p[k].cast<float>();
			nf_[k] = n[k].cast<float>();
		}
	}

	/* Refines (o, d) on every `every`-th point; returns the robust scatter and the share of
	 * the points on a face. */
	std::pair<double, double> refineFrom(
	    Eigen::Vector3d &o, Eigen::Vector3d &d, int rounds, int iterations, size_t every)
	{
		size_t onFaces = 0;
		for (int round = 0; round < rounds; round++) {
			const FaceResult faces = classifyFaces(pf_, nf_, o, d);
			onFaces = 0;
			for (size_t k = 0; k < face.size(); k++) {
				face[k] = faces.face[k] == static_cast<uint8_t>(Face::Break)
				    ? 2
				    : faces.face[k];
				base_[k] = face[k] == 2 || k % every != 0 ? 0.0 : 1.0;
				onFaces += face[k] != 2;
			}
			fit.origin = o;
			fit.direction = d;
			fit.refine(iterations, base_);
			o = fit.origin;
			d = fit.direction;
		}
		return {fit.scale, static_cast<double>(onFaces) / std::max<size_t>(face.size(), 1)};
	}

	std::vector<uint8_t> face; // 0 exterior, 1 interior, 2 break (declared before fit, which refers to it)
	ProfileFit fit;

    private:
	std::vector<Eigen::Vector3f> pf_, nf_;
	std::vector<double> base_;
};

/* A candidate axis after a short refinement. */
struct Screened {
	Eigen::Vector3d o, d;
	double scale, share, radius;
};

using AxisLine = std::pair<Eigen::Vector3d, Eigen::Vector3d>; // (point, direction)

/* The line complex's candidates (and `more`), each refined a little on a quarter of the sample,
 * on all cores (each with its own refiner: the figures are the same as one after the other). */

std::vector<Screened> screenCandidates(const LineComplexAxis &lc,
    const std::vector<Eigen::Vector3d> &p, const std::vector<Eigen::Vector3d> &n,
    const std::array<int, 2> &spans, const std::vector<AxisLine> &more = {})
{
	auto logger = log::category("unfold");
	std::vector<AxisLine> starts = {{lc.point, lc.direction}}, all = lc.candidates;
	all.insert(all.end(), more.begin(), more.end());
	for (const auto &cand : all) {
		bool same = false;
		for (const auto &st : starts)
			same = same
			    || (std::abs(st.second.dot(cand.second)) > std::cos(2.0 * kDeg)
				&& (st.first - cand.first).norm() < 2.0);
		if (!same && cand.first.allFinite() && cand.second.allFinite())
			starts.push_back(cand);
	}
	std::vector<Screened> screened(starts.size());
	std::vector<double> rms(starts.size());
	cv::parallel_for_(cv::Range(0, static_cast<int>(starts.size())), [&](const cv::Range &range) {
		for (int c = range.start; c < range.end; c++) {
			FaceRefiner refiner(p, n, spans);
			auto st = starts[c];
			const auto [scale, share] = refiner.refineFrom(st.first, st.second, 2, 8, 4);
			/* The median distance of the face points from the axis. */
			const Eigen::Vector3d d = st.second.normalized();
			std::vector<double> r;
			for (size_t k = 0; k < p.size(); k++)
				if (refiner.face[k] != 2)
					r.push_back((p[k] - st.first - (p[k] - st.first).dot(d) * d).norm());
			const double radius = r.empty() ? 0.0 : median(r);
			screened[c] = {st.first, st.second, scale, share, radius};
			rms[c] = std::sqrt(
			    refiner.fit.lastCost / std::max<size_t>(refiner.fit.lastCount, 1));
		}
	});
	for (size_t c = 0; c < screened.size(); c++)
		logger->debug("fragment axis candidate: scatter {:.3f} mm, {:.0f} % on faces, "
			      "radius {:.0f} mm, rms {:.5f}",
		    screened[c].scale, 100.0 * screened[c].share, screened[c].radius, rms[c]);
	return screened;
}

/* The largest share of points on the faces among the candidates within maxRadiusMm (a cylinder
 * is also the limit of surfaces of revolution about an axis far across it). */
double bestShareWithin(const std::vector<Screened> &screened, double maxRadiusMm)
{
	double bestShare = 0.0;
	for (const auto &sc : screened)
		if (sc.radius <= maxRadiusMm)
			bestShare = std::max(bestShare, sc.share);
	return bestShare;
}

/* Of the screened candidates within maxRadiusMm, the one whose profiles fit best among those
 * that keep most points on the faces; -1 when none. */
int pickCandidate(const std::vector<Screened> &screened, double maxRadiusMm)
{
	const double bestShare = bestShareWithin(screened, maxRadiusMm);
	int pick = -1;
	for (size_t k = 0; k < screened.size(); k++)
		if (screened[k].radius <= maxRadiusMm && screened[k].share >= 0.8 * bestShare
		    && (pick < 0 || screened[k].scale < screened[pick].scale))
			pick = static_cast<int>(k);
	return pick;
}

/* Other candidates that fit as well (within 5 % of the scatter) but end elsewhere: the shape
 * does not choose between them (a valley of the fit, or a patch whose two curvatures two axes
 * explain), so the axis is known no better than their distance (degrees, mm). */
std::pair<double, double> tieSpread(const std::vector<Screened> &screened, int pick,
    const Eigen::Vector3d &o, const Eigen::Vector3d &dIn, double maxRadiusMm)
{
	constexpr double kTie = 0.05;
	const Eigen::Vector3d d = dIn.normalized();
	const double bestShare = bestShareWithin(screened, maxRadiusMm);
	double spreadDeg = 0.0, spreadMm = 0.0;
	for (size_t k = 0; k < screened.size(); k++) {
		if (static_cast<int>(k) == pick || screened[k].radius > maxRadiusMm
		    || screened[k].share < 0.8 * bestShare
		    || screened[k].scale > (1.0 + kTie) * screened[pick].scale)
			continue;
		const Eigen::Vector3d dk = screened[k].d.normalized();
		spreadDeg = std::max(spreadDeg, std::acos(std::min(1.0, std::abs(dk.dot(d)))) / kDeg);
		const Eigen::Vector3d a = pointInPlane(screened[k].o, dk, o, d) - o;
		spreadMm = std::max(spreadMm, (a - a.dot(d) * d).norm());
	}
	return {spreadDeg, spreadMm};
}

/* The sds by the fit's own covariance, s^2 (J^T J)^-1 at the solution: of the direction
 * (degrees) and of the place across the axis (mm); 0 with too few points. */
std::pair<double, double> covarianceSd(const ProfileFit &fit)
{
	if (fit.lastCount <= 8)
		return {0.0, 0.0};
	const double s2 = fit.lastCost / static_cast<double>(fit.lastCount - 4);
	const Eigen::Matrix4d cov
	    = s2 * (fit.lastJtJ + 1e-12 * Eigen::Matrix4d::Identity()).inverse();
	return {std::sqrt(std::max(0.0, cov(0, 0) + cov(1, 1))) / kDeg,
	    std::sqrt(std::max(0.0, cov(2, 2) + cov(3, 3)))};
}

/* 2b. A level end (a rim's lip, a horizontal circle) gives the direction where the profile
 * alone leaves it in a long valley (a bowl's rim is near a sphere's piece: there the profile's
 * fit strays along the valley's floor by degrees): when the lip's plane is flat and known
 * better than the profile's axis (profileSdDeg), the axis takes its normal and the profile gives
 * its place. Kept when the profile fits about as well about it. Returns the direction's sd, or
 * -1 when no level end is used (o, d as they were). A lip over a narrow arc is no help: its plane
 * tilts about the chord on the lever of the arc's sagitta. */
double holdByLevelEnds(const std::vector<Eigen::Vector3d> &p, FaceRefiner &refiner,
    Eigen::Vector3d &o, Eigen::Vector3d &d, double profileSdDeg, const Eigen::Vector3d &centroid,
    const SherdAxisOptions &options, int &used)
{
	auto logger = log::category("unfold");
	ProfileFit &fit = refiner.fit;
	const double band = std::max(0.05, 2.0 * fit.scale);
	const double flat = std::max(0.3, 3.0 * fit.scale);
	std::vector<LevelEnd> ends;
	for (LevelEnd &e : findLevelEnds(p, centroid, o, d, band, flat, options.lipGateDeg))
		if (e.sdDeg <= options.lipMaxSdDeg)
			ends.push_back(std::move(e));
	/* Two ends that disagree: the better determined one alone. */
	if (ends.size() == 2
	    && std::acos(std::min(1.0, ends[0].normal.dot(ends[1].normal))) / kDeg
		> 3.0 * std::hypot(ends[0].sdDeg, ends[1].sdDeg) + 0.1)
		ends.erase(ends.begin() + (ends[0].sdDeg <= ends[1].sdDeg ? 1 : 0));
	if (ends.empty())
		return -1.0;
	Eigen::Vector3d sum = Eigen::Vector3d::Zero();
	double info = 0.0;
	for (const LevelEnd &e : ends) {
		const double w = 1.0 / std::max(e.sdDeg * e.sdDeg, 1e-12);
		sum += w * e.normal;
		info += w;
	}
	const double lipSdDeg = 1.0 / std::sqrt(info);
	if (!(lipSdDeg < profileSdDeg)) {
		logger->debug("fragment axis: {} level end(s), sd {:.3f} deg, not used: the profile's "
			      "axis is known to {:.3f} deg",
		    ends.size(), lipSdDeg, profileSdDeg);
		return -1.0;
	}
	const Eigen::Vector3d o0 = o, d0 = d;
	const double scale0 = fit.scale;
	/* The axis keeps its point at the fragment's middle as it turns. */
	o = pointInPlane(o, d, centroid, d);
	d = sum.normalized();
	fit.positionOnly = true;
	refiner.refineFrom(o, d, 2, 12, 1);
	const bool kept = fit.scale <= 1.25 * scale0;
	logger->debug("fragment axis: {} level end(s), tilt {:.2f} deg, scatter {:.3f} mm, sd {:.3f} "
		      "deg; {} (profile scatter {:.3f} to {:.3f} mm)",
	    ends.size(), ends[0].tiltDeg, ends[0].scatterMm, lipSdDeg, kept ? "used" : "not used",
	    scale0, fit.scale);
	if (kept) {
		used = static_cast<int>(ends.size());
		return lipSdDeg;
	}
	fit.positionOnly = false;
	o = o0;
	d = d0;
	refiner.refineFrom(o, d, 1, 12, 1);
	return -1.0;
}

/* The points' angles about the axis (from the fragment's middle direction, so that its arc does
 * not wrap) and heights along it, from `mid`. */
struct AxisCoordinates {
	std::vector<double> theta, z;
	double tMin = 1e9, tMax = -1e9, zMin = 1e300, zMax = -1e300;
	double arcDeg = 0.0; // the degree bins the points cover
};

AxisCoordinates axisCoordinates(
    const std::vector<Eigen::Vector3d> &p, const Eigen::Vector3d &mid, const Eigen::Vector3d &d)
{
	AxisCoordinates c;
	const size_t n = p.size();
	const Eigen::Matrix3d R = alignedFrame(d);
	c.theta.resize(n);
	c.z.resize(n);
	double sc = 0.0, ss = 0.0;
	for (size_t k = 0; k < n; k++) {
		const Eigen::Vector3d a = R * (p[k] - mid);
		c.theta[k] = std::atan2(a.y(), a.x());
		c.z[k] = a.z();
		sc += std::cos(c.theta[k]);
		ss += std::sin(c.theta[k]);
	}
	std::tie(c.tMin, c.tMax) = recentreAngles(c.theta, sc, ss);
	std::vector<uint8_t> bins(360, 0);
	for (size_t k = 0; k < n; k++) {
		c.zMin = std::min(c.zMin, c.z[k]);
		c.zMax = std::max(c.zMax, c.z[k]);
		bins[std::clamp(static_cast<int>((c.theta[k] + M_PI) / (2.0 * M_PI) * 360.0), 0, 359)]
		    = 1;
	}
	c.arcDeg = std::count(bins.begin(), bins.end(), 1);
	return c;
}

/* 3. The standard deviations by a bootstrap over 5 x 5 blocks of the surface (their residuals are
 * correlated within, as a decoration's are): (degrees, mm at mid). */
std::pair<double, double> bootstrapSd(const std::vector<Eigen::Vector3d> &p,
    const std::vector<uint8_t> &face, const AxisCoordinates &c, const Eigen::Vector3d &mid,
    const Eigen::Vector3d &d, bool positionOnly, const std::array<int, 2> &spans,
    const SherdAxisOptions &options)
{
	constexpr int kBlocks = 5;
	const size_t n = p.size();
	std::vector<int> block(n);
	for (size_t k = 0; k < n; k++) {
		const int bt = std::clamp(
		    static_cast<int>((c.theta[k] - c.tMin) / std::max(c.tMax - c.tMin, 1e-9) * kBlocks),
		    0, kBlocks - 1);
		const int bz = std::clamp(
		    static_cast<int>((c.z[k] - c.zMin) / std::max(c.zMax - c.zMin, 1e-9) * kBlocks), 0,
		    kBlocks - 1);
		block[k] = bz * kBlocks + bt;
	}
	/* The replicates' draws in order (the same figures whatever the threads), then the
	 * replicates on all cores. */
	std::mt19937 rng(options.seed);
	std::uniform_int_distribution<int> pick(0, kBlocks * kBlocks - 1);
	const int reps = std::max(options.bootstrap, 0);
	std::vector<std::array<double, kBlocks * kBlocks>> times(reps);
	std::vector<Eigen::Vector4d> jitters(reps);
	for (int b = 0; b < reps; b++) {
		times[b].fill(0.0);
		for (int k = 0; k < kBlocks * kBlocks; k++)
			times[b][pick(rng)] += 1.0;
		/* Each replicate starts a few degrees off, so that where the fit has a long valley (a
		 * flat piece) the replicates spread along it instead of staying put. */
		std::normal_distribution<double> jitter(0.0, 1.0);
		const double j0 = jitter(rng), j1 = jitter(rng), j2 = jitter(rng), j3 = jitter(rng);
		jitters[b] = Eigen::Vector4d(options.jitterDeg * kDeg * j0, options.jitterDeg * kDeg * j1,
		    0.25 * options.jitterDeg * j2, 0.25 * options.jitterDeg * j3);
	}
	std::vector<Eigen::Vector3d> dirs(reps), mids(reps);
	cv::parallel_for_(cv::Range(0, reps), [&](const cv::Range &range) {
		for (int b = range.start; b < range.end; b++) {
			std::vector<double> w(n);
			for (size_t k = 0; k < n; k++)
				w[k] = face[k] == 2 ? 0.0 : times[b][block[k]];
			ProfileFit rep(p, face, spans);
			rep.positionOnly = positionOnly;
			rep.origin = mid;
			rep.direction = d;
			rep.apply(jitters[b]);
			rep.refine(8, w);
			Eigen::Vector3d db = rep.direction;
			if (db.dot(d) < 0.0)
				db = -db;
			dirs[b] = db;
			mids[b] = pointInPlane(rep.origin, db, mid, d);
		}
	});
	double a2 = 0.0, m2 = 0.0;
	for (size_t b = 0; b < dirs.size(); b++) {
		const double ang = std::acos(std::min(1.0, dirs[b].dot(d)));
		a2 += ang * ang;
		const Eigen::Vector3d off = mids[b] - mid;
		m2 += (off - off.dot(d) * d).squaredNorm();
	}
	if (dirs.empty())
		return {0.0, 0.0};
	return {std::sqrt(a2 / dirs.size()) / kDeg, std::sqrt(m2 / dirs.size())};
}

/* The refusal when the shape does not determine the axis: a piece this flat around has no
 * curvature to tell its axis by (a 40 mm piece of a jar 700 mm across landed 2 to 22 degrees off,
 * each time with a small sd), or the sds exceed the limits. */
Status refusal(const SherdAxisResult &r, const SherdAxisOptions &options)
{
	char buf[320];
	if (r.arcDeg < options.minArcDeg) {
		std::snprintf(buf, sizeof(buf),
		    "the fragment's axis is not determined by its shape: it covers only %.0f degrees "
		    "around the best axis (%.0f mm across, at least %.0f degrees needed): it is too "
		    "flat for one; %s",
		    r.arcDeg, 2.0 * r.meanRadiusMm, options.minArcDeg, kRefuse);
		return {StatusCode::NotRotational, buf};
	}
	if (!(r.sdDeg <= options.maxSdDeg)
	    || !(r.sdMm <= options.maxSdShare * std::max(r.meanRadiusMm, 1.0))) {
		std::snprintf(buf, sizeof(buf),
		    "the fragment's axis is not determined by its shape (sd %.1f deg, %.1f mm at its "
		    "middle): it is too small or too flat for one; %s",
		    r.sdDeg, r.sdMm, kRefuse);
		return {StatusCode::NotRotational, buf};
	}
	return {};
}

} // namespace

namespace
{

/* The cross-validated losses of a span choice, at debug level. */
void logSpanChoice(const std::vector<int> &choices, const SpanChoice &c)
{
	auto logger = log::category("unfold");
	for (int f = 0; f < 2; f++) {
		if (c.loss[f].empty())
			continue;
		std::string line;
		for (size_t k = 0; k < choices.size(); k++) {
			char buf[48];
			std::snprintf(buf, sizeof(buf), " %d: %.3g", choices[k], c.loss[f][k]);
			line += buf;
		}
		logger->debug("fragment axis: the {}'s profile, cross-validated loss (mm^2) by spans{}",
		    f == 0 ? "exterior" : "interior", line);
	}
}

/* Each face's profile as flexible as its shape asks (a carination's bend is sharper
 * than profileSpans follow: the misfit along it pulls the axis off, and about the right
 * axis the fit is worse than about a wrong one). When the fewest spans' cross-validated
 * loss exceeds the best's by kTrigger on a face, the candidates are screened again with the
 * most flexible profile (the axis at hand among them) and the best refined; about it a face
 * takes the spans of the least loss when the fewest's exceeds it by kNeeded (a misfit as
 * large as the noise), else the fewest; and when both faces keep the fewest, the first pick
 * stands. */
void adaptSpans(const LineComplexAxis &lc, const std::vector<Eigen::Vector3d> &p,
    const std::vector<Eigen::Vector3d> &nn, const SherdAxisOptions &options,
    const std::array<int, 2> &fewest, FaceRefiner &refiner, std::vector<Screened> &screened,
    int &pick, Eigen::Vector3d &o, Eigen::Vector3d &d)
{
	ProfileFit &fit = refiner.fit;
	constexpr double kTrigger = 1.2, kNeeded = 2.0;
	const std::vector<int> choices = spanChoices(options);
	if (choices.size() > 1) {
		SpanChoice chosen = chooseSpans(p, refiner.face, o, d, choices);
		logSpanChoice(choices, chosen);
		if (std::max(chosen.excess[0], chosen.excess[1]) > kTrigger) {
			const std::vector<Screened> first = screened;
			const int firstPick = pick;
			const std::array<int, 2> most = {choices.back(), choices.back()};
			fit.setSpans(most);
			std::vector<Screened> again = screenCandidates(lc, p, nn, most, {{o, d}});
			if (const int k = pickCandidate(again, options.maxRadiusMm); k >= 0) {
				screened = std::move(again);
				pick = k;
				o = screened[pick].o;
				d = screened[pick].d;
			}
			refiner.refineFrom(o, d, 2, 12, 1);
			for (int round = 0; round < 2; round++) {
				chosen = chooseSpans(p, refiner.face, o, d, choices);
				logSpanChoice(choices, chosen);
				std::array<int, 2> spans = fewest;
				for (int f = 0; f < 2; f++)
					if (chosen.excess[f] > kNeeded)
						spans[f] = chosen.spans[f];
				if (round == 0 && spans == fewest) {
					screened = first;
					pick = firstPick;
					o = screened[pick].o;
					d = screened[pick].d;
				}
				if (spans == fit.spans())
					break;
				fit.setSpans(spans);
				refiner.refineFrom(o, d, 2, 12, 1);
				if (spans == fewest)
					break;
			}
		}
	}
}

} // namespace

SherdAxisResult estimateSherdAxis(const std::vector<Eigen::Vector3f> &points,
    const std::vector<Eigen::Vector3f> &normals, const SherdAxisOptions &options)
{
	SherdAxisResult result;
	auto logger = log::category("unfold");
	const Sample sample = sampleWithNormals(points, normals, options);
	if (!sample.status.ok()) {
		result.status = sample.status;
		return result;
	}
	const std::vector<Eigen::Vector3d> &p = sample.p, &nn = sample.n;
	const size_t want = p.size();
	result.pointsUsed = want;

	/* 1. The line complex of the normals of the faces (a break's normals do not meet the axis:
	 * a broken end's run along the section's tangent). */
	const std::vector<uint8_t> onFace = wallFacePoints(p, nn, 6.0, 0.7);
	const std::vector<double> lcWeights(onFace.begin(), onFace.end());
	const LineComplexAxis lc = fitLineComplexAxis(p, nn, lcWeights);
	if (!lc.ok) {
		result.status = {StatusCode::NotRotational,
		    std::string("the fragment's axis is not determined: its normals are all parallel "
				"(a flat piece); ")
			+ kRefuse};
		return result;
	}
	result.pitchMm = lc.pitchMm;

	/* 2. The axis with each face's profile: the candidates from the line complex, each refined
	 * a little; the best refined to the end. */
	const std::array<int, 2> fewest
	    = {std::max(1, options.profileSpans), std::max(1, options.profileSpans)};
	FaceRefiner refiner(p, nn, fewest);
	ProfileFit &fit = refiner.fit;
	std::vector<Screened> screened = screenCandidates(lc, p, nn, fewest);
	int pick = pickCandidate(screened, options.maxRadiusMm);
	if (pick < 0) {
		result.status = {StatusCode::NotRotational,
		    "the fragment's axis is not determined: every axis its shape allows lies farther "
		    "than "
			+ std::to_string(static_cast<int>(options.maxRadiusMm))
			+ " mm from it (a flat piece); " + kRefuse};
		return result;
	}
	Eigen::Vector3d o = screened[pick].o, d = screened[pick].d;
	refiner.refineFrom(o, d, 2, 12, 1);
	/* 2a. Each face's profile as flexible as its shape asks (adaptSpans). */
	adaptSpans(lc, p, nn, options, fewest, refiner, screened, pick, o, d);
	result.profileSpans = fit.spans();
	Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
	for (const auto &q : p)
		centroid += q;
	centroid /= static_cast<double>(want);
	auto [spreadDeg, spreadMm] = tieSpread(screened, pick, o, d, options.maxRadiusMm);
	const double lipSdDeg = holdByLevelEnds(p, refiner, o, d,
	    std::max(covarianceSd(fit).first, 0.5 * spreadDeg), centroid, options, result.levelEnds);
	const bool lipUsed = lipSdDeg >= 0.0;
	/* With a level end the direction is the lip's: no candidate ties with it. */
	if (lipUsed)
		spreadDeg = spreadMm = 0.0;
	if (d.z() < 0.0)
		d = -d;
	const Eigen::Vector3d mid = pointInPlane(o, d, centroid, d);
	result.direction = d;
	result.point = mid;
	result.residualMm = fit.scale;
	result.initialErrorDeg = std::acos(std::min(1.0, std::abs(lc.direction.dot(d)))) / kDeg;

	/* The arc and the mean radius in the axis' frame. */
	const AxisCoordinates coords = axisCoordinates(p, mid, d);
	std::vector<double> radius;
	for (size_t k = 0; k < want; k++)
		if (refiner.face[k] == 0) {
			const Eigen::Vector3d a = p[k] - mid;
			radius.push_back((a - a.dot(d) * d).norm());
		}
	result.meanRadiusMm = radius.empty() ? 0.0 : median(radius);
	result.arcDeg = coords.arcDeg;

	/* 3. The standard deviations: the largest of the bootstrap's, the fit's covariance (the
	 * bootstrap misses what no resampling moves, the covariance the residuals' correlation),
	 * half the distance to a tie, and the lip's. */
	if (options.bootstrap > 0)
		std::tie(result.sdDeg, result.sdMm)
		    = bootstrapSd(p, refiner.face, coords, mid, d, lipUsed, fit.spans(), options);
	{
		const auto [covDeg, covMm] = covarianceSd(fit);
		if (!lipUsed)
			result.sdDeg = std::max(result.sdDeg, covDeg);
		result.sdMm = std::max(result.sdMm, covMm);
	}
	result.sdDeg = std::max({result.sdDeg, 0.5 * spreadDeg, lipSdDeg});
	result.sdMm = std::max(result.sdMm, 0.5 * spreadMm);
	logger->debug("fragment axis: line complex {:.2f} deg from the refined one (pitch {:.3f} "
		      "mm); sd {:.3f} deg, {:.3f} mm; radius {:.1f} mm, arc {:.0f} deg, residual "
		      "{:.3f} mm, {} level end(s)",
	    result.initialErrorDeg, result.pitchMm, result.sdDeg, result.sdMm, result.meanRadiusMm,
	    result.arcDeg, result.residualMm, result.levelEnds);
	result.status = refusal(result, options);
	return result;
}

} // namespace relicscan::unfold

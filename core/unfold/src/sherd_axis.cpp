#include "relicscan/unfold/sherd_axis.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <random>

#include <Eigen/Dense>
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
	ProfileFit(
	    const std::vector<Eigen::Vector3d> &points, const std::vector<uint8_t> &face, int spans)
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
			std::vector<Eigen::Vector2d> q;
			const Eigen::Matrix3d R = alignedFrame(direction);
			for (size_t i = 0; i < points_.size(); i++)
				if (face_[i] == f && weights[i] > 0.0) {
					const Eigen::Vector3d a = R * (points_[i] - origin);
					q.emplace_back(std::hypot(a.x(), a.y()), a.z());
				}
			ProfileFrame &fr = frames_[f];
			present_[f] = q.size() >= 30;
			if (!present_[f])
				continue;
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
			const double lo = us[us.size() / 200],
				     hi = us[us.size() - 1 - us.size() / 200];
			fr.u0 = lo - 0.05 * (hi - lo);
			fr.u1 = hi + 0.05 * (hi - lo);
			if (!(fr.u1 > fr.u0 + 1e-6))
				fr.u1 = fr.u0 + 1.0;
		}
	}

	/* The weighted residuals at the axis moved by x. */
	void residuals(const Eigen::Vector4d &x, Eigen::VectorXd &res) const
	{
		const Eigen::Matrix3d R0 = alignedFrame(direction);
		const Eigen::Vector3d e1 = R0.row(0).transpose(), e2 = R0.row(1).transpose();
		const Eigen::Vector3d d = (direction + x(0) * e1 + x(1) * e2).normalized();
		const Eigen::Vector3d o = origin + x(2) * e1 + x(3) * e2;
		const Eigen::Matrix3d R = alignedFrame(d);
		res.setZero(static_cast<Eigen::Index>(points_.size()));
		const int nc = spans_ + 3;
		for (int f = 0; f < 2; f++) {
			if (!present_[f])
				continue;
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
				    = Eigen::Vector2d(std::hypot(a.x(), a.y()), a.z()) - fr.centre;
				const double t = (q.dot(fr.u) - fr.u0) / (fr.u1 - fr.u0) * spans_;
				double bb[4];
				const int s = cubicBasis(t, spans_, bb);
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
	int spans_;
	ProfileFrame frames_[2];
	bool present_[2] = {false, false};
};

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

SherdAxisResult estimateSherdAxis(const std::vector<Eigen::Vector3f> &points,
    const std::vector<Eigen::Vector3f> &normals, const SherdAxisOptions &options)
{
	SherdAxisResult result;
	auto logger = log::category("unfold");
	if (!normals.empty() && normals.size() != points.size()) {
		result.status = {StatusCode::InvalidArgument,
		    "the fragment's axis needs one normal per point, or none"};
		return result;
	}
	/* The sample: points (with a normal, when given), evenly through the cloud's order. */
	std::vector<size_t> usable;
	for (size_t i = 0; i < points.size(); i++)
		if (points[i].allFinite() && (normals.empty() || normals[i].norm() > 0.5f))
			usable.push_back(i);
	if (usable.size() < 100) {
		result.status = {StatusCode::TooFewPoints,
		    "too few points to find the fragment's axis: " + std::to_string(usable.size())
			+ " (at least 100 needed)"};
		return result;
	}
	const size_t want = std::min(usable.size(), std::max<size_t>(options.samplePoints, 100));
	std::vector<Eigen::Vector3d> p(want), nn(want);
	for (size_t k = 0; k < want; k++) {
		const size_t i = usable[k * usable.size() / want];
		p[k] = points[i].cast<double>();
		if (!normals.empty())
			nn[k] = normals[i].cast<double>().normalized();
	}
	/* Without normals: each sample point's from the plane through the cloud's points within
	 * normalRadiusMm (a wide patch: the line complex needs normals good to a fraction of a
	 * degree, which a few neighbours' plane is not on a noisy scan). */
	if (normals.empty()) {
		/* Over at most kTreePoints of the cloud: enough neighbours within the radius for a
		 * plane, and the tree and its searches stay cheap on a dense scan. */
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
		std::vector<int> idx;
		std::vector<float> dist;
		for (size_t k = 0; k < want; k++) {
			nn[k].setZero();
			const pcl::PointXYZ q(static_cast<float>(p[k].x()),
			    static_cast<float>(p[k].y()), static_cast<float>(p[k].z()));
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
				const Eigen::Vector3d v
				    = (*cloud)[j].getVector3fMap().cast<double>() - c;
				cov += v * v.transpose();
			}
			Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
			nn[k] = eig.eigenvectors().col(0).normalized();
		}
	}
	result.pointsUsed = want;
	const std::string refuse = "give it with --axis X,Y,Z,DX,DY,DZ";

	/* 1. The line complex of the normals of the faces (a break's normals do not meet the axis:
	 * a broken end's run along the section's tangent). */
	const std::vector<uint8_t> onFace = wallFacePoints(p, nn, 6.0, 0.7);
	std::vector<double> lcWeights(want);
	for (size_t k = 0; k < want; k++)
		lcWeights[k] = onFace[k];
	const LineComplexAxis lc = fitLineComplexAxis(p, nn, lcWeights);
	if (!lc.ok) {
		result.status = {StatusCode::NotRotational,
		    "the fragment's axis is not determined: its normals are all parallel (a flat "
		    "piece); "
			+ refuse};
		return result;
	}
	result.pitchMm = lc.pitchMm;

	/* 2. The axis with each face's profile, the faces told about the axis at hand (twice). */
	std::vector<uint8_t> face(want, 0);
	std::vector<Eigen::Vector3f> pf(want), nf(want);
	for (size_t k = 0; k < want; k++) {
		pf[k] = p[k].cast<float>();
		nf[k] = nn[k].cast<float>();
	}
	std::vector<double> base(want, 1.0);
	ProfileFit fit(p, face, std::max(1, options.profileSpans));
	/* Rounds of: the faces about the axis at hand, then the axis with their profiles. Returns
	 * the robust scatter and the share of the points on a face. */
	auto refineFrom = [&](Eigen::Vector3d &o, Eigen::Vector3d &d, int rounds, int iterations,
			      size_t every) {
		size_t onFaces = 0;
		for (int round = 0; round < rounds; round++) {
			const FaceResult faces = classifyFaces(pf, nf, o, d);
			onFaces = 0;
			for (size_t k = 0; k < want; k++) {
				face[k] = faces.face[k] == static_cast<uint8_t>(Face::Break)
				    ? 2
				    : faces.face[k];
				base[k] = face[k] == 2 || k % every != 0 ? 0.0 : 1.0;
				onFaces += face[k] != 2;
			}
			fit.origin = o;
			fit.direction = d;
			fit.refine(iterations, base);
			o = fit.origin;
			d = fit.direction;
		}
		return std::make_pair(fit.scale, static_cast<double>(onFaces) / want);
	};
	/* The candidates from the line complex, each refined a little; the one whose profiles fit
	 * best (among those that keep most points on the faces) is refined to the end. */
	std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> starts
	    = {{lc.point, lc.direction}};
	for (const auto &cand : lc.candidates) {
		bool same = false;
		for (const auto &st : starts)
			same = same
			    || (std::abs(st.second.dot(cand.second)) > std::cos(2.0 * kDeg)
				&& (st.first - cand.first).norm() < 2.0);
		if (!same && cand.first.allFinite() && cand.second.allFinite())
			starts.push_back(cand);
	}
	struct Screened {
		Eigen::Vector3d o, d;
		double scale, share, radius;
	};
	/* The median distance of the face points from an axis. */
	auto radiusAbout = [&](const Eigen::Vector3d &o, const Eigen::Vector3d &d) {
		std::vector<double> r;
		for (size_t k = 0; k < want; k++)
			if (face[k] != 2)
				r.push_back((p[k] - o - (p[k] - o).dot(d) * d).norm());
		return r.empty() ? 0.0 : median(r);
	};
	std::vector<Screened> screened;
	for (auto st : starts) {
		const auto [scale, share]
		    = refineFrom(st.first, st.second, 2, 8, 4); // on a quarter of the sample
		const double radius = radiusAbout(st.first, st.second.normalized());
		screened.push_back({st.first, st.second, scale, share, radius});
		logger->debug("fragment axis candidate: scatter {:.3f} mm, {:.0f} % on faces, "
			      "radius {:.0f} mm, rms {:.5f}",
		    scale, 100.0 * share, radius,
		    std::sqrt(fit.lastCost / std::max<size_t>(fit.lastCount, 1)));
	}
	/* A cylinder is also the limit of surfaces of revolution about an axis far across it: an
	 * axis farther than any vessel's is no candidate. */
	double bestShare = 0.0;
	for (const auto &sc : screened)
		if (sc.radius <= options.maxRadiusMm)
			bestShare = std::max(bestShare, sc.share);
	int pick = -1;
	for (size_t k = 0; k < screened.size(); k++)
		if (screened[k].radius <= options.maxRadiusMm
		    && screened[k].share >= 0.8 * bestShare
		    && (pick < 0 || screened[k].scale < screened[pick].scale))
			pick = static_cast<int>(k);
	if (pick < 0) {
		result.status = {StatusCode::NotRotational,
		    "the fragment's axis is not determined: every axis its shape allows lies "
		    "farther than "
			+ std::to_string(static_cast<int>(options.maxRadiusMm))
			+ " mm from it (a flat piece); " + refuse};
		return result;
	}
	Eigen::Vector3d o = screened[pick].o, d = screened[pick].d;
	refineFrom(o, d, 2, 12, 1);
	/* Other candidates that fit as well (within kTie of the scatter) but end elsewhere: the
	 * shape does not choose between them (a valley of the fit, or a patch whose two curvatures
	 * two axes explain), so the axis is known no better than their distance. */
	constexpr double kTie = 0.05;
	double spreadDeg = 0.0, spreadMm = 0.0;
	for (size_t k = 0; k < screened.size(); k++) {
		if (static_cast<int>(k) == pick || screened[k].radius > options.maxRadiusMm
		    || screened[k].share < 0.8 * bestShare
		    || screened[k].scale > (1.0 + kTie) * screened[pick].scale)
			continue;
		const Eigen::Vector3d dk = screened[k].d.normalized();
		spreadDeg = std::max(
		    spreadDeg, std::acos(std::min(1.0, std::abs(dk.dot(d.normalized())))) / kDeg);
		const Eigen::Vector3d a = pointInPlane(screened[k].o, dk, o, d.normalized()) - o;
		spreadMm = std::max(spreadMm, (a - a.dot(d.normalized()) * d.normalized()).norm());
	}
	if (d.z() < 0.0)
		d = -d;
	Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
	for (const auto &q : p)
		centroid += q;
	centroid /= static_cast<double>(want);
	const Eigen::Vector3d mid = pointInPlane(o, d, centroid, d);
	result.direction = d;
	result.point = mid;
	result.residualMm = fit.scale;
	result.initialErrorDeg = std::acos(std::min(1.0, std::abs(lc.direction.dot(d)))) / kDeg;

	/* The arc, the mean radius and the blocks of the bootstrap in the axis' frame. */
	const Eigen::Matrix3d R = alignedFrame(d);
	std::vector<double> theta(want), z(want), radius;
	for (size_t k = 0; k < want; k++) {
		const Eigen::Vector3d a = R * (p[k] - mid);
		theta[k] = std::atan2(a.y(), a.x());
		z[k] = a.z();
		if (face[k] == 0)
			radius.push_back(std::hypot(a.x(), a.y()));
	}
	result.meanRadiusMm = radius.empty() ? 0.0 : median(radius);
	/* Angles about the fragment's middle direction, so that its arc does not wrap. */
	double sc = 0.0, ss = 0.0;
	for (double t : theta) {
		sc += std::cos(t);
		ss += std::sin(t);
	}
	const double thetaMid = std::atan2(ss, sc);
	double tMin = 1e9, tMax = -1e9, zMin = 1e300, zMax = -1e300;
	std::vector<uint8_t> bins(360, 0);
	for (size_t k = 0; k < want; k++) {
		theta[k] = std::remainder(theta[k] - thetaMid, 2.0 * M_PI);
		tMin = std::min(tMin, theta[k]);
		tMax = std::max(tMax, theta[k]);
		zMin = std::min(zMin, z[k]);
		zMax = std::max(zMax, z[k]);
		bins[std::clamp(static_cast<int>((theta[k] + M_PI) / (2.0 * M_PI) * 360.0), 0, 359)]
		    = 1;
	}
	result.arcDeg = std::count(bins.begin(), bins.end(), 1);

	/* 3. The standard deviations: a bootstrap over 5 x 5 blocks of the surface (their residuals
	 * are correlated within, as a decoration's are). */
	if (options.bootstrap > 0) {
		constexpr int kBlocks = 5;
		std::vector<int> block(want);
		for (size_t k = 0; k < want; k++) {
			const int bt = std::clamp(static_cast<int>((theta[k] - tMin)
						      / std::max(tMax - tMin, 1e-9) * kBlocks),
			    0, kBlocks - 1);
			const int bz = std::clamp(
			    static_cast<int>((z[k] - zMin) / std::max(zMax - zMin, 1e-9) * kBlocks),
			    0, kBlocks - 1);
			block[k] = bz * kBlocks + bt;
		}
		std::mt19937 rng(options.seed);
		std::uniform_int_distribution<int> pick(0, kBlocks * kBlocks - 1);
		std::vector<Eigen::Vector3d> dirs, mids;
		for (int b = 0; b < options.bootstrap; b++) {
			std::vector<double> times(kBlocks * kBlocks, 0.0);
			for (int k = 0; k < kBlocks * kBlocks; k++)
				times[pick(rng)] += 1.0;
			std::vector<double> w(want);
			for (size_t k = 0; k < want; k++)
				w[k] = face[k] == 2 ? 0.0 : times[block[k]];
			ProfileFit rep(p, face, std::max(1, options.profileSpans));
			/* Each replicate starts a few degrees off, so that where the fit has a long
			 * valley (a flat piece) the replicates spread along it instead of staying
			 * put. */
			std::normal_distribution<double> jitter(0.0, 1.0);
			rep.origin = mid;
			rep.direction = d;
			rep.apply(Eigen::Vector4d(options.jitterDeg * kDeg * jitter(rng),
			    options.jitterDeg * kDeg * jitter(rng),
			    0.25 * options.jitterDeg * jitter(rng),
			    0.25 * options.jitterDeg * jitter(rng)));
			rep.refine(8, w);
			Eigen::Vector3d db = rep.direction;
			if (db.dot(d) < 0.0)
				db = -db;
			dirs.push_back(db);
			mids.push_back(pointInPlane(rep.origin, db, mid, d));
		}
		double a2 = 0.0, m2 = 0.0;
		for (size_t b = 0; b < dirs.size(); b++) {
			const double ang = std::acos(std::min(1.0, dirs[b].dot(d)));
			a2 += ang * ang;
			const Eigen::Vector3d off = mids[b] - mid;
			m2 += (off - off.dot(d) * d).squaredNorm();
		}
		result.sdDeg = std::sqrt(a2 / dirs.size()) / kDeg;
		result.sdMm = std::sqrt(m2 / dirs.size());
	}
	/* The fit's own covariance, s^2 (J^T J)^-1 at the solution: the larger of the two is kept
	 * (the bootstrap misses what no resampling moves, the covariance the residuals'
	 * correlation). */
	if (fit.lastCount > 8) {
		const double s2 = fit.lastCost / static_cast<double>(fit.lastCount - 4);
		const Eigen::Matrix4d cov
		    = s2 * (fit.lastJtJ + 1e-12 * Eigen::Matrix4d::Identity()).inverse();
		result.sdDeg = std::max(
		    result.sdDeg, std::sqrt(std::max(0.0, cov(0, 0) + cov(1, 1))) / kDeg);
		result.sdMm
		    = std::max(result.sdMm, std::sqrt(std::max(0.0, cov(2, 2) + cov(3, 3))));
	}
	result.sdDeg = std::max(result.sdDeg, 0.5 * spreadDeg);
	result.sdMm = std::max(result.sdMm, 0.5 * spreadMm);
	logger->debug("fragment axis: line complex {:.2f} deg from the refined one (pitch {:.3f} "
		      "mm); sd {:.3f} deg, "
		      "{:.3f} mm; radius {:.1f} mm, arc {:.0f} deg, residual {:.3f} mm",
	    result.initialErrorDeg, result.pitchMm, result.sdDeg, result.sdMm, result.meanRadiusMm,
	    result.arcDeg, result.residualMm);
	/* A piece this flat around has no curvature to tell its axis by: the fit's valley runs
	 * for degrees (a 40 mm piece of a jar 700 mm across landed 2 to 22 degrees off, each time
	 * with a small sd). */
	if (result.arcDeg < options.minArcDeg) {
		char buf[320];
		std::snprintf(buf, sizeof(buf),
		    "the fragment's axis is not determined by its shape: it covers only %.0f "
		    "degrees around the "
		    "best axis (%.0f mm across, at least %.0f degrees needed): it is too flat for "
		    "one; %s",
		    result.arcDeg, 2.0 * result.meanRadiusMm, options.minArcDeg, refuse.c_str());
		result.status = {StatusCode::NotRotational, buf};
		return result;
	}
	if (!(result.sdDeg <= options.maxSdDeg)
	    || !(result.sdMm <= options.maxSdShare * std::max(result.meanRadiusMm, 1.0))) {
		char buf[320];
		std::snprintf(buf, sizeof(buf),
		    "the fragment's axis is not determined by its shape (sd %.1f deg, %.1f mm at "
		    "its middle): it is "
		    "too small or too flat for one; %s",
		    result.sdDeg, result.sdMm, refuse.c_str());
		result.status = {StatusCode::NotRotational, buf};
	}
	return result;
}

} // namespace relicscan::unfold

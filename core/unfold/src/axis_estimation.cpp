#include "relicscan/unfold/axis_estimation.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

#include <Eigen/Dense>
#include <opencv2/core/utility.hpp>

#include "relicscan/common/log.h"
#include "relicscan/common/parallel.h"
#include "relicscan/unfold/sherd_axis.h"
#include "robust.h"

namespace relicscan::unfold {

namespace {

constexpr int kSlices = 24;
constexpr double kSliceLo = 0.06, kSliceHi = 0.94; // interior of the height range (no lids)

struct SliceFit {
	std::vector<Eigen::Vector3d> centres; // (cx, cy, z) in the frame of the trial axis
	std::vector<double> weights;
	/* Per slice, the lever of a tilt on its centre: z + k R (k = dR/dz, the slice's slope). A
	 * trial axis tilted by delta from the true one cuts a slice whose radius grows with the tilt
	 * on one side (k delta x), so the fitted centre moves by delta (z + k R), not delta z: a bowl
	 * (k > 1) would otherwise overshoot at every iteration and never converge. */
	std::vector<double> levers;
	double scatter = 1e9; // relative radial scatter
	double meanRadius = 0.0;
	double inlierShare = 0.0; // share of points within the inlier band of their slice's section model
	double ovality = 0.0;     // the median of the slices' second harmonic over their radius
	size_t points = 0;        // points in the slices
};

/* The inlier band about a slice's section model: 3 robust sigmas, between 2 % and 5 % of the
 * radius (a noisy scan is not refused for its noise, nor a box accepted for its scatter). */
constexpr double kInlierMin = 0.02, kInlierMax = 0.05;

/* A whole vessel's sections are no flatter than this (the second harmonic over the radius). */
constexpr double kMaxWholeOvality = 0.25;

/* A whole vessel's fit with at least this inlier share is not second-guessed. */
constexpr double kSureShare = 0.8;

/* A whole vessel's axis has at least this share of the sampled normals in its meridian planes. */
constexpr double kMinMeridionalShare = 0.5;

/* The input's Z wins over a direction whose inlier share is at most this much larger. */
constexpr double kPreferZ = 0.02;

/* One slice of a trial axis (aligned points a, its members, its fitted circle c, its middle
 * height zc). */
struct Slice {
	bool ok = false;
	Eigen::Vector3d centre;
	double radius = 0.0, slope = 0.0;
	size_t inliers = 0;
	size_t innerInliers = 0; // on an inner wall inside the section
	double ovality = 0.0;    // the section model's second harmonic over its radius
	std::vector<double> residuals;
};

Slice fitSlice(const std::vector<Eigen::Vector3d> &a, const std::vector<size_t> &members, const CircleFit &c, double zc)
{
	Slice slice;
	slice.ok = true;
	slice.centre = Eigen::Vector3d(c.centre.x(), c.centre.y(), zc);
	slice.radius = c.radius;
	/* Radial residuals about the circle, with the radius allowed to change linearly
	 * with height inside the slice (vases, cones). */
	double szz = 0, szr = 0, sr = 0, sz = 0;
	const double nk = static_cast<double>(members.size());
	std::vector<double> rr(members.size()), dz(members.size());
	for (size_t m = 0; m < members.size(); m++) {
		const Eigen::Vector3d &p = a[members[m]];
		rr[m] = std::hypot(p.x() - c.centre.x(), p.y() - c.centre.y());
		dz[m] = p.z() - zc;
		szz += dz[m] * dz[m];
		szr += dz[m] * rr[m];
		sr += rr[m];
		sz += dz[m];
	}
	const double meanR = sr / nk, meanZ = sz / nk;
	const double varZ = szz / nk - meanZ * meanZ;
	const double slope = varZ > 1e-12 ? (szr / nk - meanZ * meanR) / varZ : 0.0;
	slice.residuals.resize(rr.size());
	for (size_t m = 0; m < rr.size(); m++)
		slice.residuals[m] = rr[m] - (meanR + slope * (dz[m] - meanZ));
	slice.slope = slope;
	/* The section model the inliers are counted against: the radius as a0 + s dz + the
	 * first and second harmonics of the angle (an oval, hand-made section is a relic),
	 * Huber-weighted so that a handle or a lid in the slice does not move it. */
	constexpr int kTerms = 6;
	const size_t ns = members.size();
	std::vector<std::array<double, kTerms>> X(ns);
	std::vector<double> res;
	std::vector<uint8_t> bin(ns);
	for (size_t m = 0; m < ns; m++) {
		const Eigen::Vector3d &p = a[members[m]];
		const double dx = p.x() - c.centre.x(), dy = p.y() - c.centre.y();
		bin[m] = static_cast<uint8_t>(std::clamp(static_cast<int>((std::atan2(dy, dx) + M_PI) / (2 * M_PI) * 36.0), 0, 35));
		/* cos and sin of the angle about the centre, and of twice it. */
		const double cs = rr[m] > 0.0 ? dx / rr[m] : 1.0, sn = rr[m] > 0.0 ? dy / rr[m] : 0.0;
		X[m] = {1.0, dz[m], cs, sn, cs * cs - sn * sn, 2.0 * sn * cs};
	}
	double sigma = 0.0;
	Eigen::Matrix<double, kTerms, 1> coef = robustLinearFit<kTerms>(X, rr, 1e-3 * c.radius, res, sigma);
	double band = std::clamp(3.0 * sigma, kInlierMin * c.radius, kInlierMax * c.radius);
	/* Two walls in the slice (a vessel scanned inside, a lid that outnumbers the wall):
	 * the fit lies between them, with many points far to either side of it. The section
	 * is the outer one: fitted again, twice, to the points outside the band's inner edge. */
	auto far = [&](int side) {
		size_t count = 0;
		for (size_t m = 0; m < ns; m++)
			count += side * res[m] > band;
		return count;
	};
	if (far(-1) >= ns * 15 / 100 && far(1) >= ns * 15 / 100) {
		for (int pass = 0; pass < 2; pass++) {
			std::vector<std::array<double, kTerms>> Xo;
			std::vector<double> ro, reso;
			for (size_t m = 0; m < ns; m++)
				if (res[m] > -band) {
					Xo.push_back(X[m]);
					ro.push_back(rr[m]);
				}
			if (Xo.size() < 12)
				break;
			coef = robustLinearFit<kTerms>(Xo, ro, 1e-3 * c.radius, reso, sigma);
			for (size_t m = 0; m < ns; m++) {
				double v = 0.0;
				for (int t = 0; t < kTerms; t++)
					v += X[m][t] * coef(t);
				res[m] = rr[m] - v;
			}
			band = std::clamp(3.0 * sigma, kInlierMin * c.radius, kInlierMax * c.radius);
		}
	}
	/* A slice is a section when its inliers go at least 60 degrees around the centre (a
	 * straight strip fits a huge circle that it hardly goes around). */
	std::array<uint8_t, 36> around{};
	for (size_t m = 0; m < ns; m++)
		if (std::abs(res[m]) <= band) {
			slice.inliers++;
			around[bin[m]] = 1;
		}
	if (std::count(around.begin(), around.end(), 1) < 6)
		slice.inliers = 0;
	/* A vessel scanned inside too: its inner wall is a second section inside the first
	 * (the median of the points well inside the model, and those within the band of it),
	 * round as well when it holds a tenth of the slice and goes 60 degrees around. It
	 * counts in the share, not in the slice's weight (the centres are the outer wall's). */
	if (slice.inliers > 0) {
		std::vector<double> inside;
		for (size_t m = 0; m < ns; m++)
			if (res[m] < -2.0 * band)
				inside.push_back(res[m]);
		if (inside.size() >= ns / 10 && inside.size() >= 12) {
			const double level = medianInPlace(inside);
			std::array<uint8_t, 36> innerAround{};
			size_t inner = 0;
			for (size_t m = 0; m < ns; m++)
				if (std::abs(res[m] - level) <= band) {
					inner++;
					innerAround[bin[m]] = 1;
				}
			if (inner >= ns / 10 && std::count(innerAround.begin(), innerAround.end(), 1) >= 6)
				slice.innerInliers = inner;
		}
	}
	/* The section's centre: the circle's moved by the model's first harmonic (to first
	 * order the offset of the centre), so that an oval section (whose circle fit scatters
	 * by its ovality) or a lid, base or handle cut by the slice (which the Huber weights
	 * leave out) does not move it. */
	slice.centre = Eigen::Vector3d(c.centre.x() + coef(2), c.centre.y() + coef(3), zc);
	slice.radius = coef(0);
	slice.ovality = coef(0) > 0.0 ? std::hypot(coef(4), coef(5)) / coef(0) : 1.0;
	return slice;
}

SliceFit fitSlices(const std::vector<Eigen::Vector3d> &sample, const Eigen::Vector3d &origin,
		   const Eigen::Vector3d &direction)
{
	SliceFit fit;
	const Eigen::Matrix3d R = alignedFrame(direction);
	std::vector<Eigen::Vector3d> a(sample.size());
	std::vector<double> zs(sample.size());
	for (size_t i = 0; i < sample.size(); i++) {
		a[i] = R * (sample[i] - origin);
		zs[i] = a[i].z();
	}
	std::vector<double> sorted = zs;
	const size_t lo1 = sorted.size() / 100, hi1 = sorted.size() - 1 - sorted.size() / 100;
	selectInPlace(sorted.data(), sorted.size(), lo1);
	const double z0 = sorted[lo1];
	selectInPlace(sorted.data(), sorted.size(), hi1);
	const double z1 = sorted[hi1];
	const double height = z1 - z0;
	if (!(height > 0.0))
		return fit;
	const double lo = z0 + kSliceLo * height, step = (kSliceHi - kSliceLo) * height / kSlices;
	std::vector<std::vector<size_t>> members(kSlices);
	for (size_t i = 0; i < a.size(); i++) {
		int k = static_cast<int>(std::floor((zs[i] - lo) / step));
		if (k >= 0 && k < kSlices)
			members[k].push_back(i);
	}
	std::vector<Slice> slices(kSlices);
	cv::parallel_for_(cv::Range(0, kSlices), [&](const cv::Range &range) {
		std::vector<Eigen::Vector2d> xy;
		for (int k = range.start; k < range.end; k++) {
			if (members[k].size() < 12)
				continue;
			xy.clear();
			for (size_t i : members[k])
				xy.emplace_back(a[i].x(), a[i].y());
			const CircleFit c = fitCircle(xy);
			if (c.ok)
				slices[k] = fitSlice(a, members[k], c, lo + (k + 0.5) * step);
		}
	});
	std::vector<double> residuals, ovalities;
	double radiusSum = 0.0;
	int radiusCount = 0;
	/* The share is the mean of the slices' shares: a lid or a base inside the height range holds
	 * many points in one slice, and is one slice of 24. */
	double shareSum = 0.0;
	int shareSlices = 0;
	size_t total = 0;
	for (int k = 0; k < kSlices; k++) {
		total += members[k].size();
		if (members[k].size() >= 12)
			shareSlices++;
		if (!slices[k].ok)
			continue;
		shareSum += static_cast<double>(slices[k].inliers + slices[k].innerInliers) / members[k].size();
		fit.centres.push_back(slices[k].centre);
		/* A slice weighs by its inliers (a slice cutting a lid or a handle weighs less). */
		fit.weights.push_back(static_cast<double>(slices[k].inliers));
		fit.levers.push_back(slices[k].centre.z() + slices[k].slope * slices[k].radius);
		residuals.insert(residuals.end(), slices[k].residuals.begin(), slices[k].residuals.end());
		radiusSum += slices[k].radius;
		radiusCount++;
		ovalities.push_back(slices[k].ovality);
	}
	fit.points = total;
	if (radiusCount < 3)
		return fit;
	fit.meanRadius = radiusSum / radiusCount;
	fit.scatter = robustScale(residuals) / std::max(fit.meanRadius, 1e-9);
	fit.inlierShare = shareSlices ? shareSum / shareSlices : 0.0;
	fit.ovality = median(ovalities);
	return fit;
}

struct Trial {
	Eigen::Vector3d origin, direction;
	SliceFit fit;
};

/* Iterates the axis to the line through its slices' centres. A trial whose inlier share is
 * still below giveUpShare after a few iterations is abandoned (it cannot beat the trial that
 * set it). */
Trial refine(const std::vector<Eigen::Vector3d> &sample, Eigen::Vector3d origin,
	     Eigen::Vector3d direction, int maxIterations = 12, double giveUpShare = -1.0)
{
	Trial trial{origin, direction, {}};
	for (int iter = 0; iter < maxIterations; iter++) {
		SliceFit fit = fitSlices(sample, origin, direction);
		trial = {origin, direction, fit};
		if (fit.centres.size() < 3)
			return trial;
		if (iter >= 2 && fit.inlierShare < giveUpShare)
			return trial;
		/* Weighted line through the slice centres against their levers (see SliceFit):
		 * c = (alpha + beta L, gamma + delta L). */
		Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
		Eigen::Vector2d bx = Eigen::Vector2d::Zero(), by = Eigen::Vector2d::Zero();
		for (size_t k = 0; k < fit.centres.size(); k++) {
			const double w = fit.weights[k], z = fit.levers[k];
			A(0, 0) += w;
			A(0, 1) += w * z;
			A(1, 1) += w * z * z;
			bx += w * Eigen::Vector2d(fit.centres[k].x(), fit.centres[k].x() * z);
			by += w * Eigen::Vector2d(fit.centres[k].y(), fit.centres[k].y() * z);
		}
		A(1, 0) = A(0, 1);
		const Eigen::Vector2d lx = A.ldlt().solve(bx), ly = A.ldlt().solve(by);
		const Eigen::Matrix3d R = alignedFrame(direction);
		const Eigen::Vector3d newOrigin = origin + R.transpose() * Eigen::Vector3d(lx(0), ly(0), 0.0);
		const Eigen::Vector3d newDirection =
			(R.transpose() * Eigen::Vector3d(lx(1), ly(1), 1.0)).normalized();
		const double shift = (newOrigin - origin).norm();
		const double turn = std::acos(std::clamp(newDirection.dot(direction), -1.0, 1.0));
		origin = newOrigin;
		direction = newDirection;
		log::category("unfold")->trace("axis iteration {}: shift {:.5f} mm, turn {:.6f} deg, share {:.3f}", iter, shift,
					       turn * 180.0 / M_PI, fit.inlierShare);
		/* Converged: 2 um and 0.001 degrees (the slices' centres are not exact: smaller steps
		 * are their noise). */
		if (shift < 2e-3 && turn < 2e-5)
			break;
	}
	trial = {origin, direction, fitSlices(sample, origin, direction)};
	return trial;
}

Eigen::Vector3d orientLikeInputZ(Eigen::Vector3d d)
{
	const Eigen::Vector3d refs[3] = {Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitY(),
					 Eigen::Vector3d::UnitX()};
	for (const auto &ref : refs) {
		const double c = d.dot(ref);
		if (std::abs(c) > 1e-3)
			return c < 0 ? Eigen::Vector3d(-d) : d;
	}
	return d;
}

} // namespace

Eigen::Matrix3d alignedFrame(const Eigen::Vector3d &direction)
{
	const Eigen::Vector3d z = direction.normalized();
	Eigen::Vector3d x = Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitX().dot(z) * z;
	if (x.norm() < 1e-6)
		x = Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitY().dot(z) * z;
	x.normalize();
	const Eigen::Vector3d y = z.cross(x);
	Eigen::Matrix3d R;
	R.row(0) = x.transpose();
	R.row(1) = y.transpose();
	R.row(2) = z.transpose();
	return R;
}

CircleFit fitCircle(const std::vector<Eigen::Vector2d> &pts)
{
	CircleFit fit;
	const size_t n = pts.size();
	if (n < 3)
		return fit;
	/* Algebraic (Kasa) start, centred for conditioning. */
	Eigen::Vector2d mean = Eigen::Vector2d::Zero();
	for (const auto &p : pts)
		mean += p;
	mean /= static_cast<double>(n);
	Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
	Eigen::Vector3d b = Eigen::Vector3d::Zero();
	for (const auto &p0 : pts) {
		const Eigen::Vector2d p = p0 - mean;
		const Eigen::Vector3d row(p.x(), p.y(), 1.0);
		const double rhs = -(p.squaredNorm());
		A += row * row.transpose();
		b += row * rhs;
	}
	const Eigen::Vector3d s = A.ldlt().solve(b);
	Eigen::Vector2d c(-s(0) / 2.0, -s(1) / 2.0);
	double r2 = c.squaredNorm() - s(2);
	if (!(r2 > 0.0) || !std::isfinite(r2))
		return fit;
	double r = std::sqrt(r2);

	/* Geometric refinement with Huber weights. */
	std::vector<double> res(n);
	double scale = 0.0;
	for (int iter = 0; iter < 8; iter++) {
		for (size_t i = 0; i < n; i++)
			res[i] = ((pts[i] - mean) - c).norm() - r;
		scale = std::max(robustScale(res), 1e-9);
		const double k = 1.345 * scale;
		Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
		Eigen::Vector3d g = Eigen::Vector3d::Zero();
		for (size_t i = 0; i < n; i++) {
			const Eigen::Vector2d d = (pts[i] - mean) - c;
			const double dist = d.norm();
			if (dist < 1e-12)
				continue;
			const Eigen::Vector3d J(-d.x() / dist, -d.y() / dist, -1.0);
			const double w = std::abs(res[i]) <= k ? 1.0 : k / std::abs(res[i]);
			H += w * J * J.transpose();
			g += w * J * res[i];
		}
		const Eigen::Vector3d step = H.ldlt().solve(-g);
		if (!step.allFinite())
			break;
		c += step.head<2>();
		r += step(2);
		if (step.norm() < 1e-7 * std::max(1.0, r))
			break;
	}
	for (size_t i = 0; i < n; i++)
		res[i] = ((pts[i] - mean) - c).norm() - r;
	fit.ok = r > 0.0 && std::isfinite(r);
	fit.centre = c + mean;
	fit.radius = r;
	fit.scatter = robustScale(res);
	return fit;
}

namespace {

/* The share of the circle about the axis (o, d) that the points cover, in 1-degree bins. */
double coverageAbout(const std::vector<Eigen::Vector3d> &points, const Eigen::Vector3d &o, const Eigen::Vector3d &d)
{
	const Eigen::Matrix3d R = alignedFrame(d);
	std::vector<uint8_t> bins(360, 0);
	for (const auto &p : points) {
		const Eigen::Vector3d a = R * (p - o);
		bins[std::clamp(static_cast<int>((std::atan2(a.y(), a.x()) + M_PI) / (2.0 * M_PI) * 360.0), 0, 359)] = 1;
	}
	return std::count(bins.begin(), bins.end(), 1) / 360.0;
}

AxisResult fragmentAxis(const std::vector<Eigen::Vector3f> &points, const SherdAxisResult &sherd);

/* The share of the probe points whose surface normal lies in their meridian plane (within about
 * 15 degrees): for a surface of revolution about (o, d) nearly all do, decoration and handles
 * aside; an axis the surface's own curvature contradicts (a sherd's X direction, which took 97 %
 * "round sections") leaves most normals turned about it. Each probe's normal is the plane
 * through the sample's points within radiusMm (a grid of that cell). The probes stop as soon as
 * the share is sure to reach enough whatever the others hold (half of them suffice on a vessel):
 * the share returned is then the least they could leave, at least enough; below enough it is the
 * share of all the probes. */
double meridionalShare(const std::vector<Eigen::Vector3d> &sample, const Eigen::Vector3d &o, const Eigen::Vector3d &d,
		       double radiusMm, double enough)
{
	if (sample.size() < 50 || !(radiusMm > 0.0))
		return 1.0;
	auto key = [radiusMm](const Eigen::Vector3d &p) {
		const Eigen::Vector3i c = (p / radiusMm).array().floor().cast<int>().matrix();
		return (static_cast<uint64_t>(c.x() & 0x1fffff) << 42) | (static_cast<uint64_t>(c.y() & 0x1fffff) << 21) |
		       static_cast<uint64_t>(c.z() & 0x1fffff);
	};
	/* The grid as one sorted array of (cell, point): a cell's points are a run of it, in the
	 * order of the sample (a map of vectors cost a heap block per cell, more than the probes). */
	std::vector<std::pair<uint64_t, uint32_t>> grid(sample.size());
	for (size_t i = 0; i < sample.size(); i++)
		grid[i] = {key(sample[i]), static_cast<uint32_t>(i)};
	std::sort(grid.begin(), grid.end());
	const size_t probes = std::min<size_t>(600, sample.size());
	/* Probe k: 0 not counted (too few neighbours, no plane, on the axis), 1 counted and out of
	 * its meridian plane, 2 in it. */
	auto probe = [&](size_t k) -> uint8_t {
		const Eigen::Vector3d &p = sample[k * sample.size() / probes];
		Eigen::Vector3d c = Eigen::Vector3d::Zero();
		Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
		int m = 0;
		const Eigen::Vector3i base = (p / radiusMm).array().floor().cast<int>().matrix();
		auto cellKey = [&](int dx, int dy, int dz) {
			const Eigen::Vector3d cellCorner = ((base + Eigen::Vector3i(dx, dy, dz)).cast<double>()) * radiusMm;
			return key(cellCorner + Eigen::Vector3d::Constant(0.5 * radiusMm));
		};
		/* The 27 cells' runs of the grid. The three cells along z have consecutive keys (z is
		 * the key's low field): one search finds all three, where a search per cell (12 steps
		 * of unpredictable branches each) was nearly all of a probe's time. */
		using Run = std::pair<const std::pair<uint64_t, uint32_t> *, const std::pair<uint64_t, uint32_t> *>;
		Run runs[3][3][3]; // [dz][dy][dx]
		const std::pair<uint64_t, uint32_t> *const gridBegin = grid.data(), *const gridEnd = gridBegin + grid.size();
		auto runFrom = [&](const std::pair<uint64_t, uint32_t> *at, uint64_t cell) {
			const auto *stop = at;
			while (stop != gridEnd && stop->first == cell)
				++stop;
			return Run{at, stop};
		};
		auto search = [&](uint64_t cell) {
			return std::lower_bound(gridBegin, gridEnd, std::make_pair(cell, uint32_t(0)));
		};
		for (int dy = -1; dy <= 1; dy++)
			for (int dx = -1; dx <= 1; dx++) {
				const uint64_t below = cellKey(dx, dy, -1), mid = cellKey(dx, dy, 0), above = cellKey(dx, dy, 1);
				Run *r[3] = {&runs[0][dy + 1][dx + 1], &runs[1][dy + 1][dx + 1], &runs[2][dy + 1][dx + 1]};
				if (mid == below + 1 && above == mid + 1) {
					*r[0] = runFrom(search(below), below);
					*r[1] = runFrom(r[0]->second, mid);
					*r[2] = runFrom(r[1]->second, above);
				} else { // the z field wraps
					*r[0] = runFrom(search(below), below);
					*r[1] = runFrom(search(mid), mid);
					*r[2] = runFrom(search(above), above);
				}
			}
		/* Visited cell by cell in the order of z, then y, then x, as before: the same sums. */
		for (int dz = 0; dz < 3; dz++)
			for (int dy = 0; dy < 3; dy++)
				for (int dx = 0; dx < 3; dx++)
					for (const auto *it = runs[dz][dy][dx].first; it != runs[dz][dy][dx].second; ++it) {
						const uint32_t j = it->second;
						if ((sample[j] - p).squaredNorm() <= radiusMm * radiusMm) {
							c += sample[j];
							cov += sample[j] * sample[j].transpose();
							m++;
						}
					}
		if (m < 8)
			return 0;
		c /= m;
		cov = cov / m - c * c.transpose();
		Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
		/* A plane: its normal's spread well below the other two. */
		if (!(eig.eigenvalues()(0) < 0.2 * eig.eigenvalues()(1)))
			return 0;
		const Eigen::Vector3d n = eig.eigenvectors().col(0);
		const Eigen::Vector3d radial = (p - o) - (p - o).dot(d) * d;
		if (radial.norm() < 1e-9)
			return 0;
		const Eigen::Vector3d tangent = d.cross(radial).normalized();
		return std::abs(n.dot(tangent)) < 0.25 ? 2 : 1;
	};
	/* The probes in blocks of 64 on all cores (each reads the grid only), then counted in order
	 * with the stop between any two, as one loop would: the same share, and at most a block's
	 * probes taken past the stop. */
	constexpr size_t kBlock = 64;
	std::array<uint8_t, kBlock> outcome;
	size_t counted = 0, meridional = 0;
	/* Were every probe from k on counted and out of its plane, the share would still be this. */
	auto least = [&](size_t k) {
		return static_cast<double>(meridional) / static_cast<double>(counted + probes - k);
	};
	for (size_t k0 = 0; k0 < probes; k0 += kBlock) {
		if (meridional > 0 && least(k0) >= enough)
			return least(k0);
		const size_t k1 = std::min(probes, k0 + kBlock);
		cv::parallel_for_(cv::Range(static_cast<int>(k0), static_cast<int>(k1)), [&](const cv::Range &r) {
			for (int k = r.start; k < r.end; k++)
				outcome[k - k0] = probe(k);
		});
		for (size_t k = k0; k < k1; k++) {
			if (meridional > 0 && least(k) >= enough)
				return least(k);
			counted += outcome[k - k0] > 0;
			meridional += outcome[k - k0] == 2;
		}
	}
	return counted >= 50 ? static_cast<double>(meridional) / counted : 1.0;
}

} // namespace

AxisResult estimateAxis(const std::vector<Eigen::Vector3f> &points, const AxisOptions &options,
			const std::vector<Eigen::Vector3f> &normals)
{
	if (options.mode == AxisMode::Auto && options.found)
		return *options.found;
	AxisResult whole = estimateAxis(points, options);
	if (options.mode != AxisMode::Auto || whole.status.code() == StatusCode::TooFewPoints ||
	    whole.status.code() == StatusCode::InvalidArgument)
		return whole;
	/* A whole vessel covers the circle about its axis; a fragment does not (about the best
	 * axis of a whole one, nor about its own). */
	const size_t stride = std::max<size_t>(1, points.size() / 4000);
	std::vector<Eigen::Vector3d> sample;
	for (size_t i = 0; i < points.size(); i += stride)
		sample.push_back(points[i].cast<double>());
	/* A whole vessel's sections are round or oval (hand-made: 15 % out of round at most, the
	 * second harmonic 0.075); a thick sherd cut across an axis along it is a closed loop too, but
	 * a flat one (its 60 x 6 mm section). */
	if (whole.status.ok() && whole.ovality <= kMaxWholeOvality &&
	    coverageAbout(sample, whole.origin, whole.direction) >= options.minCoverage) {
		/* ... and its normals lie in its meridian planes. The probes' radius: three point
		 * spacings of the sample over the fitted surface. */
		double zLo = 1e300, zHi = -1e300;
		for (const auto &p : sample) {
			zLo = std::min(zLo, (p - whole.origin).dot(whole.direction));
			zHi = std::max(zHi, (p - whole.origin).dot(whole.direction));
		}
		const double area = 2.0 * M_PI * std::max(whole.meanRadius, 1e-3) * std::max(zHi - zLo, 1e-3);
		const double share =
			meridionalShare(sample, whole.origin, whole.direction, 3.0 * std::sqrt(area / sample.size()),
					kMinMeridionalShare);
		/* A weak fit (below kSureShare of the points on its sections) may be a thick sherd's
		 * closed section about an axis along it: the fragment's own axis is looked for too, and
		 * taken when it finds a fragment. */
		if (share >= kMinMeridionalShare && whole.inlierShare >= kSureShare)
			return whole;
		if (share >= kMinMeridionalShare) {
			SherdAxisOptions so;
			so.samplePoints = std::max<size_t>(options.samplePoints, 100);
			const SherdAxisResult sherd = estimateSherdAxis(
				points, normals.size() == points.size() ? normals : std::vector<Eigen::Vector3f>{}, so);
			if (!sherd.status.ok() || sherd.arcDeg >= options.minCoverage * 360.0)
				return whole;
			log::category("unfold")->info("a weak whole vessel's axis ({:.0f} % on its sections) and a fragment's "
						      "of {:.0f} degrees: the fragment's",
						      100.0 * whole.inlierShare, sherd.arcDeg);
			return fragmentAxis(points, sherd);
		}
		log::category("unfold")->info("the whole vessel's axis leaves {:.0f} % of the normals in its meridian planes: "
					      "a fragment's axis is looked for",
					      100.0 * share);
	}
	auto logger = log::category("unfold");
	SherdAxisOptions so;
	so.samplePoints = std::max<size_t>(options.samplePoints, 100);
	const SherdAxisResult sherd =
		estimateSherdAxis(points, normals.size() == points.size() ? normals : std::vector<Eigen::Vector3f>{}, so);
	AxisResult result;
	if (!sherd.status.ok()) {
		/* Not a whole vessel, nor a fragment with an axis: the whole vessel's refusal when
		 * there was one (a box, a table), else the fragment's. */
		result.status = whole.status.ok() ? sherd.status : whole.status;
		if (!whole.status.ok() && sherd.arcDeg > 0.0 && sherd.arcDeg < options.minCoverage * 360.0)
			result.status = sherd.status;
		return result;
	}
	if (sherd.arcDeg >= options.minCoverage * 360.0 && !whole.status.ok()) {
		/* Round about its own axis and still no fit as a whole vessel: not a relic of
		 * revolution, as the whole vessel's search said. */
		return whole;
	}
	logger->info("a fragment of {:.0f} degrees: its axis from its normals and profile, sd {:.2f} deg, {:.2f} mm",
		     sherd.arcDeg, sherd.sdDeg, sherd.sdMm);
	return fragmentAxis(points, sherd);
}

namespace {

AxisResult fragmentAxis(const std::vector<Eigen::Vector3f> &points, const SherdAxisResult &sherd)
{
	AxisResult result;
	result.fragment = true;
	result.arcDeg = sherd.arcDeg;
	result.sdDeg = sherd.sdDeg;
	result.sdMm = sherd.sdMm;
	result.direction = sherd.direction;
	result.meanRadius = sherd.meanRadiusMm;
	/* The origin moves along the axis to the level of the lowest point, as a whole vessel's. */
	double lowest = std::numeric_limits<double>::infinity();
	for (const auto &p : points)
		lowest = std::min(lowest, (p.cast<double>() - sherd.point).dot(sherd.direction));
	result.origin = sherd.point + lowest * sherd.direction;
	result.scatter = sherd.meanRadiusMm > 0.0 ? sherd.residualMm / sherd.meanRadiusMm : 0.0;
	/* The fit keeps no inlier share of its own: its quality is its residual against the
	 * radius (scatter). */
	result.inlierShare = 1.0;
	result.quality = 1.0;
	return result;
}

} // namespace

AxisResult estimateAxis(const std::vector<Eigen::Vector3f> &points, const AxisOptions &options)
{
	AxisResult result;
	auto logger = log::category("unfold");
	const size_t stride = std::max<size_t>(1, points.size() / std::max<size_t>(options.samplePoints, 1));
	std::vector<Eigen::Vector3d> sample;
	sample.reserve(points.size() / stride + 1);
	for (size_t i = 0; i < points.size(); i += stride)
		sample.push_back(points[i].cast<double>());
	if (sample.size() < 50) {
		result.status = {StatusCode::TooFewPoints, "too few points to find the axis: " +
								  std::to_string(points.size()) +
								  " (at least 50 needed)"};
		return result;
	}

	Trial best;
	if (options.mode == AxisMode::Auto) {
		Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
		for (const auto &p : sample)
			centroid += p;
		centroid /= static_cast<double>(sample.size());
		Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
		for (const auto &p : sample)
			cov += (p - centroid) * (p - centroid).transpose();
		Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
		/* Coarse to fine: every principal axis (a squat relic has its symmetry axis as the
		 * smallest, a tall one as the largest) and the input's Z through the centroid are
		 * refined on a quarter of the sample; the one with the largest inlier share wins, the
		 * input's Z when it fits as well (within kPreferZ of share); the winner is polished on
		 * all of the sample. */
		std::vector<Eigen::Vector3d> coarse;
		for (size_t i = 0; i < sample.size(); i += 4)
			coarse.push_back(sample[i]);
		if (coarse.size() < 200)
			coarse = sample;
		std::vector<Eigen::Vector3d> starts = {eig.eigenvectors().col(0), eig.eigenvectors().col(1),
						       eig.eigenvectors().col(2), Eigen::Vector3d::UnitZ()};
		std::vector<Trial> trials(4);
		std::vector<bool> tried(4, false);
		double bestShare = -1.0;
		int bestK = -1;
		auto record = [&](int k) {
			tried[k] = true;
			logger->debug("axis trial {}: inlier share {:.3f}, scatter {:.4f}, {} slices", k,
				      trials[k].fit.inlierShare, trials[k].fit.scatter, trials[k].fit.centres.size());
			if (trials[k].fit.centres.size() >= 3 && trials[k].fit.inlierShare > bestShare) {
				bestShare = trials[k].fit.inlierShare;
				bestK = k;
			}
		};
		/* The input's Z first (a station scan, and most exports, stand the relic on it): a
		 * share is at most 1, so when Z's is within kPreferZ of that no other direction can
		 * take its place and none is tried. */
		trials[3] = refine(coarse, centroid, starts[3], 12);
		record(3);
		const bool zSettles = trials[3].fit.centres.size() >= 3 && trials[3].fit.inlierShare >= 1.0 - kPreferZ;
		if (zSettles)
			logger->debug("axis: the input's Z fits (share {:.3f}): no other direction tried",
				      trials[3].fit.inlierShare);
		/* Else the principal axes, the best screened first. */
		std::vector<std::pair<double, int>> screen;
		for (int k = 0; k < 3 && !zSettles; k++)
			screen.emplace_back(-fitSlices(coarse, centroid, starts[k]).inlierShare, k);
		std::sort(screen.begin(), screen.end());
		for (const auto &[negShare, k] : screen) {
			/* A start within a degree of an axis already refined converges to it: that trial
			 * stands for it (a station scan's Z is its largest principal axis, or near it). */
			int same = -1;
			for (int j = 0; j < 4 && same < 0; j++)
				if (tried[j] && trials[j].fit.centres.size() >= 3 &&
				    std::abs(starts[k].normalized().dot(trials[j].direction)) > std::cos(M_PI / 180.0))
					same = j;
			if (same >= 0) {
				trials[k] = trials[same];
				tried[k] = true;
				logger->debug("axis trial {}: within a degree of trial {}", k, same);
				continue;
			}
			/* A trial still 0.3 below the best after a few iterations is given up. */
			trials[k] = refine(coarse, centroid, starts[k], 12, bestShare - 0.3);
			record(k);
		}
		if (bestK >= 0 && bestK != 3 && trials[3].fit.centres.size() >= 3 &&
		    trials[3].fit.inlierShare >= bestShare - kPreferZ)
			bestK = 3;
		if (bestK >= 0)
			best = trials[bestK];
		if (coarse.size() < sample.size() && best.fit.centres.size() >= 3)
			best = refine(sample, best.origin, best.direction, 12);
		if (best.fit.centres.size() < 3) {
			result.status = {StatusCode::NotRotational,
					 "the cloud is not a relic of revolution: no axis gives circular "
					 "cross-sections"};
			return result;
		}
		if (best.fit.inlierShare < options.minInlierShare) {
			char buf[240];
			std::snprintf(buf, sizeof(buf),
				      "the cloud is not a relic of revolution: only %.0f %% of its points lie on "
				      "round or oval cross-sections about the best axis (at least %.0f %% needed)",
				      100.0 * best.fit.inlierShare, 100.0 * options.minInlierShare);
			result.status = {StatusCode::NotRotational, buf};
			return result;
		}
		best.direction = orientLikeInputZ(best.direction);
	} else {
		Eigen::Vector3d o = Eigen::Vector3d::Zero(), d = Eigen::Vector3d::UnitZ();
		if (options.mode == AxisMode::Given) {
			o = options.point;
			d = options.direction;
			if (!(d.norm() > 1e-12) || !d.allFinite() || !o.allFinite()) {
				result.status = {StatusCode::InvalidArgument,
						 "--axis direction must be a non-zero vector"};
				return result;
			}
			d.normalize();
		}
		best = {o, d, fitSlices(sample, o, d)};
		if (best.fit.centres.size() >= 3 && best.fit.inlierShare < options.minInlierShare)
			logger->warn("the given axis fits poorly: {:.0f} % of the points lie on its cross-sections",
				     100.0 * best.fit.inlierShare);
	}

	/* The origin moves along the axis to the level of the lowest point. */
	std::vector<double> chunkLowest(chunkCount(points.size(), kPointChunk), std::numeric_limits<double>::infinity());
	forChunks(points.size(), kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		for (size_t i = begin; i < end; i++)
			chunkLowest[ch] = std::min(chunkLowest[ch], (points[i].cast<double>() - best.origin).dot(best.direction));
	});
	const double lowest = *std::min_element(chunkLowest.begin(), chunkLowest.end());
	/* Keep the point on the axis nearest the cloud's centre line. */
	result.direction = best.direction;
	result.origin = best.origin + lowest * best.direction;
	result.scatter = best.fit.centres.size() >= 3 ? best.fit.scatter : 1.0;
	result.meanRadius = best.fit.meanRadius;
	result.slicesUsed = static_cast<int>(best.fit.centres.size());
	result.inlierShare = best.fit.centres.size() >= 3 ? best.fit.inlierShare : 0.0;
	result.ovality = best.fit.centres.size() >= 3 ? best.fit.ovality : 0.0;
	result.quality = result.inlierShare;
	return result;
}

} // namespace relicscan::unfold

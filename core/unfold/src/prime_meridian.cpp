#include "relicscan/unfold/prime_meridian.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "relicscan/common/parallel.h"
#include "robust.h"

namespace relicscan::unfold {

namespace {

/* A point's coordinates after turning by -angle: x' = r cos(t - a), y' = r sin(t - a). Views of
 * the cloud's arrays, passed by value (a loop that appends to a vector then keeps them in
 * registers). */
struct Turn {
	const float *x, *y, *r, *theta;
	bool haveXy;
	float cr, sr;

	void operator()(size_t i, float &xr, float &yr) const
	{
		float px, py;
		if (haveXy) {
			px = x[i];
			py = y[i];
		} else {
			px = r[i] * std::cos(theta[i]);
			py = r[i] * std::sin(theta[i]);
		}
		xr = px * cr + py * sr;
		yr = py * cr - px * sr;
	}
};

/* The points at x' >= 0 within wide of the meridian plane, in the cloud's order, leaving out an
 * inner wall told by the normals and appendages. */
std::vector<uint32_t> wideBandOf(const CylindricalCloud &cloud, const Turn turned, float wide)
{
	const size_t n = cloud.size();
	const float cr = turned.cr, sr = turned.sr;
	const bool haveXy = turned.haveXy;
	const bool haveInward = cloud.inward.size() == n || cloud.appendage.size() == n;
	std::vector<uint8_t> skipStore;
	if (cloud.appendage.size() == n) {
		skipStore = cloud.appendage;
		if (cloud.inward.size() == n)
			for (size_t i = 0; i < n; i++)
				skipStore[i] |= cloud.inward[i];
	}
	const std::vector<uint8_t> &skip = cloud.appendage.size() == n ? skipStore : cloud.inward;
	/* Chunks of points on all cores, joined in order. */
	std::vector<std::vector<uint32_t>> parts(chunkCount(n, kPointChunk));
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		if (!haveXy) {
			for (size_t i = begin; i < end; i++) {
				if (haveInward && skip[i])
					continue;
				float xr, yr;
				turned(i, xr, yr);
				if (xr >= 0.0f && std::abs(yr) <= wide)
					parts[ch].push_back(static_cast<uint32_t>(i));
			}
			return;
		}
		/* The test for the whole chunk first (a loop that vectorises: the same arithmetic as
		 * turned()), then the indices that pass. */
		thread_local std::vector<uint8_t> pass;
		pass.resize(end - begin);
		const float *__restrict x = cloud.x.data(), *__restrict y = cloud.y.data();
		uint8_t *__restrict ok = pass.data();
		for (size_t i = begin; i < end; i++) {
			const float xr = x[i] * cr + y[i] * sr, yr = y[i] * cr - x[i] * sr;
			ok[i - begin] = (xr >= 0.0f) & (std::abs(yr) <= wide);
		}
		for (size_t i = begin; i < end; i++)
			if (ok[i - begin] && !(haveInward && skip[i]))
				parts[ch].push_back(static_cast<uint32_t>(i));
	});
	std::vector<uint32_t> wideBand;
	for (const auto &part : parts)
		wideBand.insert(wideBand.end(), part.begin(), part.end());
	return wideBand;
}

/* The band proper: the wide band's points within eps of the plane, eps widened (x 1.5, up to
 * wide) until minPoints qualify unless the half width was given. */
std::vector<uint32_t> bandOf(const std::vector<uint32_t> &wideBand, const Turn turned, float wide,
			     const MeridianOptions &options, double &eps)
{
	std::vector<uint32_t> band;
	for (int attempt = 0; attempt < 12; attempt++) {
		band.clear();
		const float e = static_cast<float>(eps);
		for (uint32_t i : wideBand) {
			float xr, yr;
			turned(i, xr, yr);
			if (std::abs(yr) <= e)
				band.push_back(i);
		}
		if (band.size() >= options.minPoints || options.halfWidthMm > 0.0 || e >= wide)
			break;
		eps = std::min<double>(eps * 1.5, wide);
	}
	return band;
}

/* The outer wall among count samples ordered outermost first (outward(k) falling): from the
 * first inwards until a gap wider than a wall; the median of their (radius, height) at(k). rs
 * and zs are buffers. */
template<typename Outward, typename At>
Eigen::Vector2d outerWallMedian(size_t count, const Outward &outward, const At &at, double gap,
				std::vector<double> &rs, std::vector<double> &zs)
{
	size_t keep = 1;
	while (keep < count && outward(keep - 1) - outward(keep) < gap)
		keep++;
	rs.clear();
	zs.clear();
	for (size_t k = 0; k < keep; k++) {
		const auto [r, z] = at(k);
		rs.push_back(r);
		zs.push_back(z);
	}
	return Eigen::Vector2d(median(rs), median(zs));
}

/* The outline ordered by bins of the polar angle about (0, zc): per bin the outer wall, from the
 * farthest point inwards until a gap wider than a wall, its median the bin's sample. */
std::vector<Eigen::Vector2d> binnedOutline(const CylindricalCloud &cloud, const std::vector<uint32_t> &band, int bins,
					   double zc, double gap, bool overBand)
{
	struct Sample {
		float dist, r, z;
	};
	/* The bins span the half turn (-pi/2 .. pi/2), or the band's own angles. */
	double angLo = -M_PI_2, angSpan = M_PI;
	if (overBand && !band.empty()) {
		double lo = M_PI, hi = -M_PI;
		for (uint32_t i : band) {
			const double ang = std::atan2(cloud.z[i] - zc, static_cast<double>(cloud.r[i]));
			lo = std::min(lo, ang);
			hi = std::max(hi, ang);
		}
		const double pad = 0.5 * (hi - lo) / bins;
		angLo = lo - pad;
		angSpan = std::max(hi - lo + 2.0 * pad, 1e-9);
	}
	std::vector<std::vector<Sample>> perBin(bins);
	for (uint32_t i : band) {
		const double r = cloud.r[i], z = cloud.z[i];
		const double ang = std::atan2(z - zc, r); // -pi/2 .. pi/2
		int b = static_cast<int>((ang - angLo) / angSpan * bins);
		b = std::clamp(b, 0, bins - 1);
		perBin[b].push_back({static_cast<float>(std::hypot(r, z - zc)), static_cast<float>(r),
				     static_cast<float>(z)});
	}
	std::vector<Eigen::Vector2d> profile;
	std::vector<double> rs, zs;
	for (auto &samples : perBin) {
		if (samples.size() < 2)
			continue;
		std::sort(samples.begin(), samples.end(),
			  [](const Sample &a, const Sample &b) { return a.dist > b.dist; });
		profile.push_back(outerWallMedian(
			samples.size(), [&](size_t k) { return samples[k].dist; },
			[&](size_t k) { return std::pair<double, double>(samples[k].r, samples[k].z); }, gap, rs, zs));
	}
	return profile;
}

/* The polar angle about the point half-way up folds where the profile's tangent line meets the
 * axis beyond it (a lip flaring over a narrow neck): the lip's bins hold the neck too, whose
 * points the outer-wall rule drops, and the outline jumps from the neck's foot to the lip's top
 * and back. Where it jumps (a step more than 4 x the median step and 3 wall gaps), the outline is
 * walked instead: from the first sample, each step about one median step ahead along the last
 * direction, the outer wall among the band points there (within 3 steps across it; from the
 * outermost inwards until a gap wider than a wall), its median the next sample. */
void walkWhereTheOutlineJumps(const CylindricalCloud &cloud, const std::vector<uint32_t> &band, double spacing,
			      double gap, double profileLength, std::vector<Eigen::Vector2d> &profile)
{
	if (profile.size() < 6)
		return;
	std::vector<double> steps;
	for (size_t k = 1; k < profile.size(); k++)
		steps.push_back((profile[k] - profile[k - 1]).norm());
	const double typical = median(steps), largest = *std::max_element(steps.begin(), steps.end());
	if (!(largest > std::max(4.0 * typical, 3.0 * gap)))
		return;
	const double h = std::max({typical, 2.0 * spacing, 0.25});
	std::vector<Eigen::Vector2d> pts;
	pts.reserve(band.size());
	for (uint32_t i : band)
		pts.emplace_back(cloud.r[i], cloud.z[i]);
	std::vector<Eigen::Vector2d> walk{profile[0]};
	Eigen::Vector2d dir = (profile[1] - profile[0]).normalized();
	const size_t maxSteps = static_cast<size_t>(4.0 * profileLength / h) + 10;
	std::vector<std::pair<double, Eigen::Vector2d>> ahead;
	std::vector<double> rs, zs;
	for (size_t step = 0; step < maxSteps && dir.allFinite(); step++) {
		const Eigen::Vector2d p = walk.back(), nrm(dir.y(), -dir.x());
		ahead.clear();
		for (const auto &q : pts) {
			const Eigen::Vector2d d = q - p;
			const double along = d.dot(dir), across = d.dot(nrm);
			if (along > 0.5 * h && along < 1.5 * h && std::abs(across) < 3.0 * h + gap)
				ahead.emplace_back(across, q);
		}
		if (ahead.size() < 2)
			break;
		std::sort(ahead.begin(), ahead.end(), [](const auto &a, const auto &b) { return a.first > b.first; });
		const Eigen::Vector2d next = outerWallMedian(
			ahead.size(), [&](size_t k) { return ahead[k].first; },
			[&](size_t k) { return std::pair<double, double>(ahead[k].second.x(), ahead[k].second.y()); }, gap,
			rs, zs);
		const Eigen::Vector2d nd = (next - p).normalized();
		if (!nd.allFinite() || nd.dot(dir) < 0.0)
			break; // turned back: the end (a rim's top seen edge-on)
		walk.push_back(next);
		dir = nd;
	}
	double walkLargest = 0.0;
	for (size_t k = 1; k < walk.size(); k++)
		walkLargest = std::max(walkLargest, (walk[k] - walk[k - 1]).norm());
	/* The walk must span the outline it replaces, in radius and in height: on a can whose base
	 * is recessed into the wall, the bins' outline runs across the base, then jumps to the
	 * wall's foot, and a walk from the axis ends at the base's rim (it would leave the base
	 * alone as the profile, the wall lost). */
	auto span = [](const std::vector<Eigen::Vector2d> &pts) {
		Eigen::Vector2d lo = pts.front(), hi = pts.front();
		for (const auto &q : pts) {
			lo = lo.cwiseMin(q);
			hi = hi.cwiseMax(q);
		}
		return Eigen::Vector2d(hi - lo);
	};
	const Eigen::Vector2d outline = span(profile), walked = span(walk);
	if (walk.size() >= 6 && walkLargest < 0.5 * largest && walked.x() >= 0.9 * outline.x() &&
	    walked.y() >= 0.9 * outline.y())
		profile = std::move(walk);
}

/* An inner wall seen past the rim: samples with a sample of a steep stretch (a wall) at the same
 * height farther out by more than a wall gap. A base has only base samples farther out and
 * stays. */
void dropInnerWall(double gap, std::vector<Eigen::Vector2d> &profile)
{
	const size_t m = profile.size();
	/* The samples through a local pointer: a store to drop would reload the vector's. */
	const Eigen::Vector2d *const samples = profile.data();
	std::vector<uint8_t> drop(m, 0);
	uint8_t *const dropped = drop.data();
	for (size_t j = 0; j + 1 < m; j++) {
		const Eigen::Vector2d &a = samples[j], &b = samples[j + 1];
		const Eigen::Vector2d dir = b - a;
		if (std::abs(dir.y()) <= std::abs(dir.x()))
			continue; // not a wall
		const double zlo = std::min(a.y(), b.y()), zhi = std::max(a.y(), b.y());
		for (size_t k = 0; k < m; k++) {
			const Eigen::Vector2d &q = samples[k];
			if (dropped[k] || q.y() < zlo || q.y() > zhi)
				continue;
			const double rWall = a.x() + (q.y() - a.y()) / dir.y() * dir.x();
			if (rWall > q.x() + gap)
				dropped[k] = 1;
		}
	}
	std::vector<Eigen::Vector2d> kept;
	for (size_t k = 0; k < m; k++)
		if (!drop[k])
			kept.push_back(profile[k]);
	profile = std::move(kept);
}

/* Moves profile[end] out along the profile's end tangent (from profile[next]) to the last point
 * of the wide band near it. Not inlined: inlined twice into its caller, its test was made a
 * select whose result the next point's test waits for (about 0.25 ms more on the bench jar, one
 * core); out of line it keeps the branch, as when it was a lambda. */
[[gnu::noinline]] void extendEnd(const CylindricalCloud &cloud, const std::vector<uint32_t> &wideBand, double nearEnd,
				 double gap, std::vector<Eigen::Vector2d> &profile, size_t end, size_t next)
{
	const Eigen::Vector2d t = (profile[end] - profile[next]).normalized();
	if (!t.allFinite())
		return;
	const Eigen::Vector2d q = profile[end];
	double reach = 0.0;
	for (uint32_t i : wideBand) {
		const Eigen::Vector2d d(cloud.r[i] - q.x(), cloud.z[i] - q.y());
		const double along = d.dot(t);
		const double across = std::abs(d.x() * t.y() - d.y() * t.x());
		if (along > reach && along < nearEnd && across < gap)
			reach = along;
	}
	profile[end] += reach * t;
}

/* A bin's median lies inside the outline's ends, and a thin band may stop short of the relic's
 * end: move each end sample out along the profile's end tangent to the last point near it in the
 * wide band. */
void extendEnds(const CylindricalCloud &cloud, const std::vector<uint32_t> &wideBand, double spacing, double gap,
		std::vector<Eigen::Vector2d> &profile)
{
	if (profile.size() < 3)
		return;
	const double nearEnd = std::max(4.0, 8.0 * spacing);
	const size_t last = profile.size() - 1;
	extendEnd(cloud, wideBand, nearEnd, gap, profile, 0, 1);
	extendEnd(cloud, wideBand, nearEnd, gap, profile, last, last - 1);
}

} // namespace

MeridianResult extractPrimeMeridian(const CylindricalCloud &cloud, const MeridianOptions &options)
{
	MeridianResult result;
	const double spacing = std::max(cloud.spacingMm, 1e-3);
	double eps = options.halfWidthMm > 0.0 ? options.halfWidthMm : 1.5 * spacing;
	const size_t n = cloud.size();
	const Turn turned{cloud.x.data(),
			  cloud.y.data(),
			  cloud.r.data(),
			  cloud.theta.data(),
			  cloud.x.size() == n && cloud.y.size() == n,
			  static_cast<float>(std::cos(options.angleRad)),
			  static_cast<float>(std::sin(options.angleRad))};
	/* One pass collects a wide band (about 10 degrees: a relic's base and rim are level over
	 * that much) used to find the outline's ends; the band proper is taken from it. */
	const float wide = static_cast<float>(std::max(6.0 * eps, 0.17 * std::max(cloud.maxRadius, 1.0)));
	const std::vector<uint32_t> wideBand = wideBandOf(cloud, turned, wide);
	const std::vector<uint32_t> band = bandOf(wideBand, turned, wide, options, eps);
	result.halfWidthMm = eps;
	result.bandPoints = band.size();
	if (band.size() < 8) {
		result.status = {StatusCode::TooFewPoints,
				 "too few points on the prime meridian (" + std::to_string(band.size()) +
					 " within " + std::to_string(eps) + " mm of the meridian plane)"};
		return result;
	}

	/* Order along the outline: bins of the polar angle about a point on the axis half-way up. */
	const double zc = 0.5 * (cloud.zMin + cloud.zMax);
	const double profileLength = (cloud.zMax - cloud.zMin) + 2.0 * cloud.maxRadius;
	/* About eight band points per bin, and bins no shorter than the point spacing. */
	const int bins = std::clamp(std::min(static_cast<int>(band.size() / 8),
					     static_cast<int>(profileLength / std::max(spacing, 0.25))),
				    24, 1500);
	const double gap = options.wallGapMm > 0.0 ? options.wallGapMm : std::max(1.5, 4.0 * spacing);
	result.profile = binnedOutline(cloud, band, bins, zc, gap, options.binsOverBand);
	walkWhereTheOutlineJumps(cloud, band, spacing, gap, profileLength, result.profile);
	dropInnerWall(gap, result.profile);
	extendEnds(cloud, wideBand, spacing, gap, result.profile);
	if (result.profile.size() < 6) {
		result.status = {StatusCode::TooFewPoints,
				 "the prime meridian has too few points to fit a curve (" +
					 std::to_string(result.profile.size()) + " profile samples)"};
		return result;
	}

	Eigen::MatrixXd q(result.profile.size(), 2);
	double length = 0.0;
	for (size_t k = 0; k < result.profile.size(); k++) {
		q.row(k) = result.profile[k].transpose();
		if (k > 0)
			length += (result.profile[k] - result.profile[k - 1]).norm();
	}
	/* At least two samples a control point: a sparse band (a cloud of tens of thousands of
	 * points) gives few samples, and a fit with about as many control points as samples, across
	 * a gap of them, is near-singular (one control point 53 m out on a 50,000-point jar). */
	const int maxCtrl = std::max(4, static_cast<int>(result.profile.size()) / 2);
	const int ctrl = std::clamp(static_cast<int>(std::round(length / options.knotSpacingMm)) + 3, 4,
				    std::min(maxCtrl, 200));
	BSplineFitResult fit = fitBSpline(q, 3, ctrl);
	if (!fit.status.ok()) {
		result.status = fit.status;
		return result;
	}
	result.curve = std::move(fit.curve);
	result.curveRmsMm = fit.rmsResidual;
	return result;
}

} // namespace relicscan::unfold

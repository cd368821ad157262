#include "relicscan/unfold/unfold.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <mutex>
#include <numeric>

#include <Eigen/Dense>
#include <opencv2/core/utility.hpp>

#include "relicscan/common/fast_math.h"
#include "relicscan/common/log.h"
#include "relicscan/common/parallel.h"
#include "relicscan/unfold/prime_meridian.h"
#include "relicscan/unfold/section_fit.h"
#include "counting_sort.h"
#include "robust.h"

namespace relicscan::unfold {

namespace {

using Clock = std::chrono::steady_clock;
constexpr double kTwoPi = 2.0 * M_PI;

double msSince(Clock::time_point t0)
{
	return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

double wrapTwoPi(double a)
{
	a = std::fmod(a, kTwoPi);
	return a < 0 ? a + kTwoPi : a;
}

double wrapPi(double a)
{
	a = wrapTwoPi(a);
	return a > M_PI ? a - kTwoPi : a;
}

/* The cross-sections: origin on the guide, plane normal (the guide's tangent), and a reference
 * frame in which section angles are measured. */
struct Sections {
	std::vector<Eigen::Vector3d> origin, tangent, e1, e2;
	std::vector<double> meridianAngle; // angle of P_i0 in the section's reference frame
	size_t size() const { return origin.size(); }
};

/* The meridian curve as a dense 3D polyline at the dial's angle. */
struct MeridianPolyline {
	std::vector<Eigen::Vector3d> p;
	std::vector<double> arc; // cumulative arc length
};

MeridianPolyline sampleMeridian(const BSplineCurve &curve, double angleRad, int samples = 4000)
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

/* The point where the meridian crosses a plane; of several, the one farthest from the plane's
 * origin (the outer profile). Falls back to the nearest end. */
Eigen::Vector3d crossPlane(const MeridianPolyline &m, const Eigen::Vector3d &o, const Eigen::Vector3d &t)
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
	const double d0 = std::abs((m.p.front() - o).dot(t)), d1 = std::abs((m.p.back() - o).dot(t));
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

struct GuideCurve {
	BSplineCurve curve; // xyz over [0, 1], bottom to top
	std::vector<Eigen::Vector3d> p; // dense samples
	std::vector<double> arc;
};

/* Index of the dense guide sample closest to the plane through the guide perpendicular at it
 * that holds q (the foot of q on the guide). */
size_t footOnGuide(const GuideCurve &g, const Eigen::Vector3d &q)
{
	size_t best = 0;
	double bestDist = 1e300;
	for (size_t k = 0; k < g.p.size(); k++) {
		const double d = (g.p[k] - q).squaredNorm();
		if (d < bestDist) {
			bestDist = d;
			best = k;
		}
	}
	return best;
}

Eigen::Vector3d guideTangent(const GuideCurve &g, size_t k)
{
	const size_t a = k > 0 ? k - 1 : 0, b = std::min(g.p.size() - 1, k + 1);
	Eigen::Vector3d t = g.p[b] - g.p[a];
	if (t.norm() < 1e-12)
		return Eigen::Vector3d::UnitZ();
	t.normalize();
	return t.z() < 0 ? Eigen::Vector3d(-t) : t;
}

void referenceFrame(const Eigen::Vector3d &t, Eigen::Vector3d &e1, Eigen::Vector3d &e2)
{
	e1 = Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitX().dot(t) * t;
	if (e1.norm() < 1e-6)
		e1 = Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitY().dot(t) * t;
	e1.normalize();
	e2 = t.cross(e1);
}

struct Patch {
	/* Paper eq. (5): P(u, v) = (1-u)(1-v) P_(i+1)j + u(1-v) P_(i+1)(j+1) + (1-u)v P_ij + uv P_i(j+1),
	 * kept as P = c + u eu + v ev + uv k (the same surface, fewer operations per evaluation). */
	Eigen::Vector3d c, eu, ev, k;
	double twist; // |k|, mm: how far the patch is from a parallelogram
	Eigen::Vector3d outward; // the normal at the patch's centre, away from the guide (set by the caller)
	Patch(const Eigen::Vector3d &a, const Eigen::Vector3d &b, const Eigen::Vector3d &c0, const Eigen::Vector3d &e)
		: c(c0), eu(e - c0), ev(a - c0), k((b - a) - (e - c0)), twist(k.norm()), outward(Eigen::Vector3d::Zero())
	{
	}
	Eigen::Vector3d at(double u, double v) const { return c + u * eu + v * (ev + u * k); }
	Eigen::Vector3d du(double v) const { return eu + v * k; }
	Eigen::Vector3d dv(double u) const { return ev + u * k; }
	const Eigen::Vector3d &duv() const { return k; }
};

/* How far from the true foot a projection may stop, mm (float output keeps 1.5e-5 mm at 200 mm). */
constexpr double kFootToleranceMm = 1e-4;

/* Closest point of the (unclamped) bilinear patch to q by Newton's method from (u, v); false
 * when it did not converge.
 * The squared distance's third derivatives are 2 k.pu and 2 k.pv (the patch is linear in u and
 * in v), so after a full Newton step e the foot is within about |k| |e|^2 mm of the true one:
 * the loop stops there instead of taking one more step to see it is small. */
bool projectToPatch(const Patch &patch, const Eigen::Vector3d &q, double &u, double &v)
{
	const Eigen::Vector3d &puv = patch.duv();
	for (int it = 0; it < 8; it++) {
		const Eigen::Vector3d r = patch.at(u, v) - q;
		const Eigen::Vector3d pu = patch.du(v), pv = patch.dv(u);
		double h11 = pu.dot(pu), h22 = pv.dot(pv), h12 = pu.dot(pv) + r.dot(puv);
		const double g1 = pu.dot(r), g2 = pv.dot(r);
		double det = h11 * h22 - h12 * h12;
		bool newton = true;
		if (!(det > 1e-18 * h11 * h22)) {
			h12 = pu.dot(pv); // Gauss-Newton when the full Hessian is not positive
			det = h11 * h22 - h12 * h12;
			newton = false;
			if (!(det > 0))
				return false;
		}
		const double inv = -1.0 / det;
		const double du = (h22 * g1 - h12 * g2) * inv;
		const double dv = (h11 * g2 - h12 * g1) * inv;
		u += std::clamp(du, -1.0, 1.0);
		v += std::clamp(dv, -1.0, 1.0);
		const double step = std::abs(du) + std::abs(dv);
		if (step < 1e-6) // a micrometre on a 1 m cell
			return true;
		if (newton && step < 1.0 && patch.twist * step * step < kFootToleranceMm)
			return true; // converged quadratically: the next step would be below the tolerance
	}
	return false;
}

} // namespace

const char *guideModeName(GuideMode m)
{
	return m == GuideMode::Axis ? "axis" : "centerline";
}

const char *splitModeName(SplitMode m)
{
	return m == SplitMode::Guide ? "guide" : "meridian";
}

const char *methodName(Method m)
{
	switch (m) {
	case Method::Paper:
		return "paper";
	case Method::Cylinder:
		return "cylinder";
	case Method::Cone:
		return "cone";
	}
	return "paper";
}

Status validateOptions(const UnfoldOptions &o)
{
	if (o.rows < 1 || o.rows > 1000)
		return {StatusCode::InvalidArgument,
			"rows must be between 1 and 1000, got " + std::to_string(o.rows)};
	if (o.cols < 3 || o.cols > 3600)
		return {StatusCode::InvalidArgument,
			"cols must be between 3 and 3600, got " + std::to_string(o.cols)};
	if (!(o.filterLo >= 0.0 && o.filterHi <= 1.0 && o.filterLo <= o.filterHi)) {
		char buf[160];
		std::snprintf(buf, sizeof(buf),
			      "filter range must lie within [0, 1] with LO <= HI, got %g:%g", o.filterLo,
			      o.filterHi);
		return {StatusCode::InvalidArgument, buf};
	}
	if (!std::isfinite(o.rotateDeg))
		return {StatusCode::InvalidArgument, "rotation must be a finite angle"};
	if (!(o.epsMm >= 0.0) || !std::isfinite(o.epsMm))
		return {StatusCode::InvalidArgument, "eps must be a positive distance in mm"};
	if (o.fourierOrder < 0 || o.fourierOrder > 16)
		return {StatusCode::InvalidArgument, "Fourier order must be 0..16"};
	return {};
}

struct Unfolder::Impl {
	cloud::PointCloud cloud;

	bool haveAxis = false;
	AxisOptions axisKey;
	AxisResult axis;
	Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity(); // aligned = rotation * (p - origin)
	/* A point in the axis-aligned frame (the cylindrical cloud keeps its x, y, z). */
	Eigen::Vector3d aligned(size_t i) const { return {cyl.x[i], cyl.y[i], cyl.z[i]}; }
	/* Whether a section (origin o, normal t, frame e1, e2) is in the aligned frame, on the axis:
	 * then a point's angle in it is its cached cyl.theta, its radius cyl.r. */
	bool sectionIsAligned(const Eigen::Vector3d &o, const Eigen::Vector3d &t, const Eigen::Vector3d &e1,
			      const Eigen::Vector3d &e2) const
	{
		return cyl.theta.size() == cyl.size() && (e1 - Eigen::Vector3d::UnitX()).norm() < 1e-12 &&
		       (e2 - Eigen::Vector3d::UnitY()).norm() < 1e-12 && (t - Eigen::Vector3d::UnitZ()).norm() < 1e-12 &&
		       o.x() == 0.0 && o.y() == 0.0;
	}
	CylindricalCloud cyl;
	/* Point indices bucketed by aligned z (counting sort): zRange() gives the points of a slab. */
	static constexpr int kBuckets = 8192;
	std::vector<uint32_t> zOrder;
	std::vector<uint32_t> bucketStart; // kBuckets + 1
	double bucketWidth = 1.0;
	std::pair<size_t, size_t> zRange(double lo, double hi) const
	{
		auto bucket = [&](double z) {
			return std::clamp(static_cast<int>(std::floor((z - cyl.zMin) / bucketWidth)), 0, kBuckets - 1);
		};
		if (hi < cyl.zMin || lo > cyl.zMax)
			return {0, 0};
		return {bucketStart[bucket(lo)], bucketStart[bucket(hi) + 1]};
	}
	double meanRadius = 0.0;

	bool haveGuide = false;
	GuideCurve guide;

	std::map<std::string, SectionFitResult> sectionCache;
	std::mutex sectionMutex; // the sections are fitted in parallel

	Status prepareAxis(const AxisOptions &options, std::map<std::string, double> &timings);
	Status prepareCenterline();
	SectionFitResult sectionFit(const Eigen::Vector3d &o, const Eigen::Vector3d &t,
				    const Eigen::Vector3d &e1, const Eigen::Vector3d &e2, double halfWidth,
				    bool axisGuide, const SectionFitOptions &fo);
};

namespace {

bool sameAxisOptions(const AxisOptions &a, const AxisOptions &b)
{
	return a.mode == b.mode && a.point == b.point && a.direction == b.direction &&
	       a.samplePoints == b.samplePoints && a.maxScatter == b.maxScatter;
}

} // namespace

Status Unfolder::Impl::prepareAxis(const AxisOptions &options, std::map<std::string, double> &timings)
{
	if (haveAxis && sameAxisOptions(options, axisKey))
		return {};
	auto t0 = Clock::now();
	haveAxis = false;
	haveGuide = false;
	sectionCache.clear();
	axis = estimateAxis(cloud.points, options);
	if (!axis.status.ok())
		return axis.status;
	rotation = alignedFrame(axis.direction);
	const size_t n = cloud.size();
	cyl.x.resize(n);
	cyl.y.resize(n);
	cyl.r.resize(n);
	cyl.theta.resize(n); // the projection's seed angle with the straight axis, kept for the dial
	cyl.z.resize(n);
	const Eigen::Matrix3f R = rotation.cast<float>();
	const Eigen::Vector3f o = axis.origin.cast<float>();
	/* The transform on all cores; the sums in order after it (the same figures as one loop). */
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t) {
		for (size_t i = begin; i < end; i++) {
			const Eigen::Vector3f a = R * (cloud.points[i] - o);
			cyl.x[i] = a.x();
			cyl.y[i] = a.y();
			cyl.z[i] = a.z();
		}
		/* From the arrays, so that the loop vectorises: the radius as glibc's hypotf
		 * computes it (a call per point otherwise), the angle a seed (1.7e-6 rad is plenty). */
		const float *__restrict x = cyl.x.data(), *__restrict y = cyl.y.data();
		float *__restrict r = cyl.r.data(), *__restrict theta = cyl.theta.data();
		for (size_t i = begin; i < end; i++) {
			r[i] = static_cast<float>(std::sqrt(double(x[i]) * x[i] + double(y[i]) * y[i]));
			theta[i] = static_cast<float>(fastAtan2(y[i], x[i]));
		}
	});
	double zMin = 1e300, zMax = -1e300, rMax = 0.0, rSum = 0.0;
	for (size_t i = 0; i < n; i++) {
		zMin = std::min<double>(zMin, cyl.z[i]);
		zMax = std::max<double>(zMax, cyl.z[i]);
		rMax = std::max<double>(rMax, cyl.r[i]);
		rSum += cyl.r[i];
	}
	/* Normals, when the input has them, tell an inner wall at once: it faces the axis. */
	cyl.inward.clear();
	if (cloud.hasNormals()) {
		cyl.inward.resize(n);
		for (size_t i = 0; i < n; i++) {
			const Eigen::Vector3f nn = R * cloud.normals[i];
			const float radial = nn.x() * cyl.x[i] + nn.y() * cyl.y[i];
			cyl.inward[i] = radial < -0.3f * nn.norm() * cyl.r[i];
		}
	}
	cyl.zMin = zMin;
	cyl.zMax = zMax;
	cyl.maxRadius = rMax;
	meanRadius = rSum / std::max<size_t>(n, 1);

	/* Point spacing from the covered area: angular coverage x mean radius x height. */
	std::vector<uint8_t> bins(360, 0);
	for (size_t i = 0; i < n; i += 7)
		bins[std::clamp(static_cast<int>((cyl.theta[i] + M_PI) / kTwoPi * 360.0), 0, 359)] = 1;
	const double coverage = std::count(bins.begin(), bins.end(), 1) / 360.0;
	const double area = std::max(coverage * kTwoPi * meanRadius * std::max(zMax - zMin, 1e-3), 1e-6);
	cyl.spacingMm = std::sqrt(area / std::max<size_t>(n, 1));

	bucketWidth = std::max((zMax - zMin) / kBuckets, 1e-9);
	zOrder.resize(n);
	bucketStart = countingSort(
		n, kBuckets,
		[&](size_t i) { return std::clamp(static_cast<int>((cyl.z[i] - zMin) / bucketWidth), 0, kBuckets - 1); },
		[&](size_t i, uint32_t at) { zOrder[at] = static_cast<uint32_t>(i); });

	axisKey = options;
	haveAxis = true;
	timings["axis"] = msSince(t0);
	return {};
}

Status Unfolder::Impl::prepareCenterline()
{
	if (haveGuide)
		return {};
	/* Circle centres of height slices, then a least-squares B-spline through them. */
	const double height = cyl.zMax - cyl.zMin;
	const int slices = std::clamp(static_cast<int>(height / std::max(3.0, 4.0 * cyl.spacingMm)), 6, 60);
	const double step = height / slices;
	std::vector<Eigen::Vector3d> centres;
	std::vector<Eigen::Vector2d> xy;
	for (int k = 0; k < slices; k++) {
		const double lo = cyl.zMin + k * step, hi = lo + step;
		const auto [b, e] = zRange(lo, hi);
		if (e - b < 20)
			continue;
		const size_t stride = std::max<size_t>(1, (e - b) / 3000);
		xy.clear();
		for (size_t it = b; it < e; it += stride) {
			const Eigen::Vector3d a = aligned(zOrder[it]);
			if (a.z() >= lo && a.z() < hi)
				xy.emplace_back(a.x(), a.y());
		}
		if (xy.size() < 20)
			continue;
		CircleFit c = fitCircle(xy);
		if (c.ok)
			centres.emplace_back(c.centre.x(), c.centre.y(), lo + 0.5 * step);
	}
	if (centres.size() < 4)
		return {StatusCode::NotRotational, "cannot trace a centre line: too few slices have circular "
						   "cross-sections"};
	/* Extend to the ends of the cloud along the end tangents. */
	Eigen::MatrixXd q(centres.size(), 3);
	for (size_t k = 0; k < centres.size(); k++)
		q.row(k) = centres[k].transpose();
	const int ctrl = std::min<int>(static_cast<int>(centres.size()), std::max(4, static_cast<int>(centres.size()) / 3));
	BSplineFitResult fit = fitBSpline(q, 3, ctrl);
	if (!fit.status.ok())
		return fit.status;
	guide.curve = fit.curve;
	constexpr int kSamples = 2000;
	guide.p.clear();
	guide.arc.clear();
	/* Dense samples, extrapolated linearly half a slice past both ends. */
	const Eigen::Vector3d p0 = fit.curve.evaluate(0.0), p1 = fit.curve.evaluate(1.0);
	Eigen::Vector3d d0 = fit.curve.derivative(0.0).normalized(), d1 = fit.curve.derivative(1.0).normalized();
	const double ext = step;
	for (int k = 0; k <= 50; k++)
		guide.p.push_back(p0 - d0 * ext * (1.0 - k / 50.0));
	for (int k = 1; k < kSamples; k++)
		guide.p.push_back(fit.curve.evaluate(static_cast<double>(k) / kSamples));
	for (int k = 0; k <= 50; k++)
		guide.p.push_back(p1 + d1 * ext * (k / 50.0));
	guide.arc.assign(guide.p.size(), 0.0);
	for (size_t k = 1; k < guide.p.size(); k++)
		guide.arc[k] = guide.arc[k - 1] + (guide.p[k] - guide.p[k - 1]).norm();
	haveGuide = true;
	return {};
}

SectionFitResult Unfolder::Impl::sectionFit(const Eigen::Vector3d &o, const Eigen::Vector3d &t,
					    const Eigen::Vector3d &e1, const Eigen::Vector3d &e2,
					    double halfWidth, bool axisGuide, const SectionFitOptions &fo)
{
	char key[256];
	std::snprintf(key, sizeof(key), "%.6f %.6f %.6f %.8f %.8f %.8f %.6f %d %.4f", o.x(), o.y(), o.z(),
		      t.x(), t.y(), t.z(), halfWidth, fo.fourierOrder, fo.wallGapMm);
	{
		std::lock_guard lock(sectionMutex);
		auto it = sectionCache.find(key);
		if (it != sectionCache.end())
			return it->second;
	}

	std::vector<SectionSample> samples;
	const bool haveInward = cyl.inward.size() == cyl.size();
	/* With the straight axis (the sections' frame is the aligned one) a sample is the point's
	 * cached angle, its height above the section and its radius. */
	const bool inAxisFrame = axisGuide && sectionIsAligned(o, t, e1, e2);
	auto add = [&](uint32_t i) {
		if (haveInward && cyl.inward[i])
			return;
		if (inAxisFrame) {
			const double s = static_cast<double>(cyl.z[i]) - o.z();
			if (std::abs(s) <= halfWidth)
				samples.push_back({cyl.theta[i], static_cast<float>(s), cyl.r[i]});
			return;
		}
		const Eigen::Vector3d p = aligned(i) - o;
		const double s = p.dot(t);
		if (std::abs(s) > halfWidth)
			return;
		const Eigen::Vector3d radial = p - s * t;
		samples.push_back({static_cast<float>(std::atan2(radial.dot(e2), radial.dot(e1))),
				   static_cast<float>(s), static_cast<float>(radial.norm())});
	};
	/* A slab holds far more points than a smooth fit needs: take an even stride. */
	if (axisGuide) {
		const auto [b, e] = zRange(o.z() - halfWidth, o.z() + halfWidth);
		const size_t stride = std::max<size_t>(1, (e - b) / (2 * fo.maxSamples));
		for (size_t k = b; k < e; k += stride)
			add(zOrder[k]);
	} else {
		const size_t stride = std::max<size_t>(1, cyl.size() / (40 * fo.maxSamples));
		for (uint32_t i = 0; i < cyl.size(); i += stride)
			add(i);
	}
	SectionFitResult fit = fitSection(samples, fo);
	std::lock_guard lock(sectionMutex);
	sectionCache.emplace(key, fit);
	return fit;
}

Unfolder::Unfolder() : impl_(std::make_unique<Impl>()) {}
Unfolder::~Unfolder() = default;

void Unfolder::setCloud(cloud::PointCloud cloud)
{
	impl_ = std::make_unique<Impl>();
	impl_->cloud = std::move(cloud);
}

const cloud::PointCloud &Unfolder::cloud() const
{
	return impl_->cloud;
}

UnfoldResult Unfolder::run(const UnfoldOptions &options)
{
	UnfoldResult result;
	Impl &m = *impl_;
	auto logger = log::category("unfold");
	auto stage = [&](const char *name) {
		if (options.progress)
			options.progress(name);
	};
	result.status = validateOptions(options);
	if (!result.status.ok())
		return result;
	if (m.cloud.size() < 100) {
		result.status = {StatusCode::TooFewPoints, "too few points to unfold: " +
								 std::to_string(m.cloud.size()) +
								 " (at least 100 needed)"};
		return result;
	}

	stage("axis");
	result.status = m.prepareAxis(options.axis, result.timingsMs);
	if (!result.status.ok())
		return result;
	result.axis = m.axis;
	result.meanRadiusMm = m.meanRadius;
	result.pointSpacingMm = m.cyl.spacingMm;
	const int rows = options.rows, cols = options.cols;
	result.rows = rows;
	result.cols = cols;
	const double rho = options.rotateDeg * M_PI / 180.0;
	const bool axisGuide = options.guide == GuideMode::Axis;

	/* Prime meridian (paper 3.2) and its B-spline (3.3). */
	stage("meridian");
	auto t0 = Clock::now();
	MeridianOptions mo;
	mo.angleRad = rho;
	mo.halfWidthMm = options.epsMm;
	MeridianResult meridian = extractPrimeMeridian(m.cyl, mo);
	if (!meridian.status.ok()) {
		result.status = meridian.status;
		return result;
	}
	result.epsMm = meridian.halfWidthMm;
	result.meridianPoints = meridian.bandPoints;
	const MeridianPolyline mline = sampleMeridian(meridian.curve, rho);
	result.timingsMs["meridian"] = msSince(t0);

	/* Guide, split points and cross-sections (3.3, Fig. 7 and 18). */
	stage("sections");
	t0 = Clock::now();
	if (!axisGuide) {
		result.status = m.prepareCenterline();
		if (!result.status.ok())
			return result;
	}
	Sections sec;
	std::vector<Eigen::Vector3d> meridianPoint(rows + 1);
	sec.origin.resize(rows + 1);
	sec.tangent.resize(rows + 1);
	sec.e1.resize(rows + 1);
	sec.e2.resize(rows + 1);
	sec.meridianAngle.resize(rows + 1);
	double zlo = 1e300, zhi = -1e300;
	size_t klo = 0, khi = 0;
	for (size_t k = 0; k < mline.p.size(); k++) {
		if (mline.p[k].z() < zlo) {
			zlo = mline.p[k].z();
			klo = k;
		}
		if (mline.p[k].z() > zhi) {
			zhi = mline.p[k].z();
			khi = k;
		}
	}
	for (int i = 0; i <= rows; i++) {
		Eigen::Vector3d o, t;
		if (options.split == SplitMode::Meridian) {
			const double s = mline.arc.back() * i / rows;
			meridianPoint[i] = atArc(mline, s);
			if (axisGuide) {
				o = Eigen::Vector3d(0, 0, meridianPoint[i].z());
				t = Eigen::Vector3d::UnitZ();
			} else {
				const size_t k = footOnGuide(m.guide, meridianPoint[i]);
				o = m.guide.p[k];
				t = guideTangent(m.guide, k);
			}
		} else {
			if (axisGuide) {
				o = Eigen::Vector3d(0, 0, zlo + (zhi - zlo) * i / rows);
				t = Eigen::Vector3d::UnitZ();
			} else {
				const size_t k0 = footOnGuide(m.guide, mline.p[klo]);
				const size_t k1 = footOnGuide(m.guide, mline.p[khi]);
				const double s = m.guide.arc[k0] + (m.guide.arc[k1] - m.guide.arc[k0]) * i / rows;
				size_t k = static_cast<size_t>(
					std::lower_bound(m.guide.arc.begin(), m.guide.arc.end(), s) - m.guide.arc.begin());
				k = std::min(k, m.guide.p.size() - 1);
				o = m.guide.p[k];
				t = guideTangent(m.guide, k);
			}
			meridianPoint[i] = crossPlane(mline, o, t);
		}
		sec.origin[i] = o;
		sec.tangent[i] = t;
		referenceFrame(t, sec.e1[i], sec.e2[i]);
		const Eigen::Vector3d rad = meridianPoint[i] - o;
		sec.meridianAngle[i] = axisGuide ? rho : std::atan2(rad.dot(sec.e2[i]), rad.dot(sec.e1[i]));
	}

	/* Control points: P_i0 on the meridian, P_ij from a robust smooth fit of the section. */
	const int stride = cols + 1;
	std::vector<Eigen::Vector3d> P((rows + 1) * stride);
	double rowSpacing = 0.0;
	for (int i = 0; i < rows; i++)
		rowSpacing += (sec.origin[i + 1] - sec.origin[i]).norm();
	rowSpacing /= rows;
	/* The slab: half a row, from the cloud's height (not the meridian's, which the dial moves). */
	if (axisGuide)
		rowSpacing = (m.cyl.zMax - m.cyl.zMin) / rows;
	const double halfWidth = std::clamp(0.5 * rowSpacing, 2.0 * m.cyl.spacingMm, 10.0);
	SectionFitOptions fo;
	fo.fourierOrder = options.fourierOrder;
	fo.wallGapMm = std::max(1.5, 4.0 * m.cyl.spacingMm);
	/* With the straight axis the fits are made on a fixed grid of heights (a quarter of the slab
	 * apart) and evaluated at the section's offset from its grid height: the dial changes the
	 * sections' heights a little and reuses the fits. */
	const double gridStep = 0.25 * halfWidth;
	/* The sections are independent: fitted on both cores. */
	cv::parallel_for_(cv::Range(0, rows + 1), [&](const cv::Range &range) {
	for (int i = range.start; i < range.end; i++) {
		Eigen::Vector3d fitOrigin = sec.origin[i];
		double fitOffset = 0.0;
		if (axisGuide) {
			const double k = std::round((sec.origin[i].z() - m.cyl.zMin) / gridStep);
			fitOrigin = Eigen::Vector3d(0, 0, m.cyl.zMin + k * gridStep);
			fitOffset = sec.origin[i].z() - fitOrigin.z();
		}
		const SectionFitResult fit = m.sectionFit(fitOrigin, sec.tangent[i], sec.e1[i], sec.e2[i],
							  halfWidth, axisGuide, fo);
		const double fallback = (meridianPoint[i] - sec.origin[i]).norm();
		P[i * stride] = meridianPoint[i];
		P[i * stride + cols] = meridianPoint[i];
		for (int j = 1; j < cols; j++) {
			const double a = sec.meridianAngle[i] + kTwoPi * j / cols;
			double r = fit.ok ? fit.radiusAt(a, fitOffset) : fallback;
			if (!(r > 0.0) || !std::isfinite(r))
				r = fallback;
			P[i * stride + j] = sec.origin[i] + r * (std::cos(a) * sec.e1[i] + std::sin(a) * sec.e2[i]);
		}
	}
	});
	result.controlPointsAligned = P;
	result.timingsMs["sections"] = msSince(t0);

	/* Developed control points (3.4): row edge lengths and meridian segment lengths kept. */
	const int seam = (cols + 1) / 2;
	result.seamColumn = seam;
	std::vector<Eigen::Vector2d> right((rows + 1) * stride, Eigen::Vector2d::Zero());
	std::vector<Eigen::Vector2d> left((rows + 1) * stride, Eigen::Vector2d::Zero());
	std::vector<double> yRow(rows + 1, 0.0);
	for (int i = 1; i <= rows; i++)
		yRow[i] = yRow[i - 1] + (P[i * stride] - P[(i - 1) * stride]).norm();

	/* Cylinder and cone developments (the peers) as functions of an aligned point. */
	double cylR = 0.0;
	int cylCount = 0;
	double coneA = 0.0, coneB = 0.0;
	{
		double sz = 0, sr = 0, szz = 0, szr = 0;
		for (int i = 0; i <= rows; i++)
			for (int j = 0; j < cols; j++) {
				const Eigen::Vector3d &p = P[i * stride + j];
				const double r = std::hypot(p.x(), p.y());
				cylR += r;
				cylCount++;
				sz += p.z();
				sr += r;
				szz += p.z() * p.z();
				szr += p.z() * r;
			}
		cylR /= std::max(cylCount, 1);
		const double nn = cylCount, var = szz / nn - (sz / nn) * (sz / nn);
		coneB = var > 1e-9 ? (szr / nn - (sz / nn) * (sr / nn)) / var : 0.0;
		coneA = sr / nn - coneB * sz / nn;
	}
	const bool coneIsCylinder = std::abs(coneB) < 1e-4;
	const double coneL = std::sqrt(1.0 + coneB * coneB);
	const double coneZa = coneIsCylinder ? 0.0 : -coneA / coneB;
	const double coneRhoLow = std::abs(zlo - coneZa) * coneL;
	/* phi: angle from the prime meridian, in (-pi, pi] (or the given side). */
	auto developAnalytic = [&](const Eigen::Vector3d &p, double phi, float &d) -> Eigen::Vector2d {
		const double r = std::hypot(p.x(), p.y());
		if (options.method == Method::Cylinder || coneIsCylinder) {
			d = static_cast<float>(r - (options.method == Method::Cylinder ? cylR : coneA));
			const double radius = options.method == Method::Cylinder ? cylR : coneA;
			return {radius * phi, p.z() - zlo};
		}
		const double ell = (r * coneB + (p.z() - coneZa)) / coneL;
		const double rr = std::abs(ell);
		const double psi = phi * std::abs(coneB) / coneL;
		d = static_cast<float>((r - (coneA + coneB * p.z())) / coneL);
		if (coneB > 0)
			return {rr * std::sin(psi), rr * std::cos(psi) - coneRhoLow};
		return {rr * std::sin(psi), coneRhoLow - rr * std::cos(psi)};
	};

	for (int i = 0; i <= rows; i++) {
		if (options.method == Method::Paper) {
			right[i * stride] = {0.0, yRow[i]};
			for (int j = 0; j < seam; j++)
				right[i * stride + j + 1] =
					right[i * stride + j] +
					Eigen::Vector2d((P[i * stride + j + 1] - P[i * stride + j]).norm(), 0.0);
			left[i * stride + cols] = {0.0, yRow[i]};
			for (int j = cols - 1; j >= seam; j--)
				left[i * stride + j] =
					left[i * stride + j + 1] -
					Eigen::Vector2d((P[i * stride + j + 1] - P[i * stride + j]).norm(), 0.0);
		} else {
			float dd;
			for (int j = 0; j <= cols; j++) {
				const double phiR = kTwoPi * j / cols;
				right[i * stride + j] = developAnalytic(P[i * stride + j], phiR, dd);
				left[i * stride + j] = developAnalytic(P[i * stride + j], phiR - kTwoPi, dd);
			}
		}
	}
	result.developedControlPoints = right;
	result.developedControlPointsLeft = left;

	/* Project every point to its patch (3.4) and develop it. */
	stage("projection");
	t0 = Clock::now();
	const size_t n = m.cloud.size();
	result.x.assign(n, 0.0f);
	result.y.assign(n, 0.0f);
	result.d.assign(n, 0.0f);
	result.cell.assign(n, 0);
	std::vector<double> sectionZ(rows + 1);
	for (int i = 0; i <= rows; i++)
		sectionZ[i] = sec.origin[i].z();

	/* With the axis the sections are planes z = z_i, increasing: a guess from the mean spacing,
	 * corrected by stepping (the split by meridian spaces them unevenly). */
	const double zStep = (sectionZ[rows] - sectionZ[0]) / rows, invZStep = zStep > 0 ? 1.0 / zStep : 0.0;
	/* With the axis, s0 - s1 below is the row's height: its inverse per row. */
	std::vector<double> invRowHeight(rows, 0.0);
	for (int i = 0; i < rows; i++)
		if (sectionZ[i + 1] - sectionZ[i] != 0.0)
			invRowHeight[i] = 1.0 / (sectionZ[i + 1] - sectionZ[i]);
	auto rowOf = [&](const Eigen::Vector3d &p) -> int {
		if (axisGuide) {
			const double z = p.z();
			int i = zStep > 0 ? static_cast<int>(std::clamp((z - sectionZ[0]) * invZStep, 0.0, double(rows - 1)))
					  : 0;
			while (i > 0 && z < sectionZ[i])
				i--;
			while (i < rows - 1 && z >= sectionZ[i + 1])
				i++;
			return i;
		}
		int lo = 0, hi = rows; // largest i with (p - O_i).t_i >= 0
		if ((p - sec.origin[0]).dot(sec.tangent[0]) < 0)
			return 0;
		while (hi - lo > 1) {
			const int mid = (lo + hi) / 2;
			if ((p - sec.origin[mid]).dot(sec.tangent[mid]) >= 0)
				lo = mid;
			else
				hi = mid;
		}
		return std::min(lo, rows - 1);
	};
	std::vector<Patch> patches;
	patches.reserve(static_cast<size_t>(rows) * cols);
	for (int i = 0; i < rows; i++)
		for (int j = 0; j < cols; j++) {
			Patch &patch = patches.emplace_back(P[i * stride + j], P[i * stride + j + 1], P[(i + 1) * stride + j],
							    P[(i + 1) * stride + j + 1]);
			const Eigen::Vector3d centre = patch.at(0.5, 0.5), normal = patch.du(0.5).cross(patch.dv(0.5));
			const Eigen::Vector3d away = centre - sec.origin[i] - (centre - sec.origin[i]).dot(sec.tangent[i]) * sec.tangent[i];
			patch.outward = normal.dot(away) < 0 ? -normal : normal;
		}
	auto patchOf = [&](int i, int j) -> const Patch & { return patches[static_cast<size_t>(i) * cols + j]; };

	/* With the straight axis the sections' frame (e1, e2) is the aligned x, y, so a point's
	 * angle in it is the one cached with the axis (the paper's method; the analytic peers
	 * take the angle itself from atan2 all the same). */
	const bool thetaIsAngle = axisGuide && options.method == Method::Paper &&
				  m.sectionIsAligned(sec.origin[0], sec.tangent[0], sec.e1[0], sec.e2[0]);
	const double colsPerRadian = cols / kTwoPi;
	std::vector<double> meridianAngle0(rows + 1);
	for (int i = 0; i <= rows; i++)
		meridianAngle0[i] = wrapTwoPi(sec.meridianAngle[i]);
	cv::parallel_for_(cv::Range(0, static_cast<int>(n)), [&](const cv::Range &range) {
		for (int idx = range.start; idx < range.end; idx++) {
			const Eigen::Vector3d q = m.aligned(idx);
			int i = rowOf(q);
			const Eigen::Vector3d rq = q - sec.origin[i];
			const double s0 = rq.dot(sec.tangent[i]);
			double frac;
			if (axisGuide) {
				frac = invRowHeight[i] != 0.0 ? s0 * invRowHeight[i] : 0.5;
			} else {
				const double s1 = (q - sec.origin[i + 1]).dot(sec.tangent[i + 1]);
				frac = (s0 - s1) != 0.0 ? s0 / (s0 - s1) : 0.5;
			}
			/* The paper's method needs the angle only to pick the column and seed u (Newton
			 * refines u): the fast atan2 does; the analytic peers use the angle itself. */
			double ang;
			if (thetaIsAngle)
				ang = m.cyl.theta[idx]; // the sections' frame is the aligned one: cached per point
			else {
				const double ay = rq.dot(sec.e2[i]), ax = rq.dot(sec.e1[i]);
				ang = options.method == Method::Paper ? fastAtan2(ay, ax) : std::atan2(ay, ax);
			}
			double rel = ang - meridianAngle0[i]; // in (-3 pi, pi]
			while (rel < 0.0)
				rel += kTwoPi;
			const double colPos = rel * colsPerRadian;
			int j = std::clamp(static_cast<int>(colPos), 0, cols - 1);
			double u = colPos - j, v = 1.0 - frac;
			if (options.method != Method::Paper) {
				const double phi = wrapPi(ang - sec.meridianAngle[i]);
				float dd = 0.0f;
				const Eigen::Vector2d xy = developAnalytic(q, phi, dd);
				result.x[idx] = static_cast<float>(xy.x());
				result.y[idx] = static_cast<float>(xy.y());
				result.d[idx] = dd;
				result.cell[idx] = i * cols + j;
				continue;
			}
			const Patch *patch = &patchOf(i, j);
			bool converged = false; // the foot is a stationary point of the patch it ends on
			for (int moves = 0; moves < 4; moves++) {
				converged = projectToPatch(*patch, q, u, v);
				int di = 0, dj = 0;
				if (u < -1e-6)
					dj = -1;
				else if (u > 1 + 1e-6)
					dj = 1;
				if (v > 1 + 1e-6 && i > 0)
					di = -1;
				else if (v < -1e-6 && i < rows - 1)
					di = 1;
				if (di == 0 && dj == 0)
					break;
				converged = false; // moved on (a crease between patches can end the loop here)
				if (dj != 0) {
					j = (j + dj + cols) % cols;
					u = dj < 0 ? std::min(1.0, u + 1.0) : std::max(0.0, u - 1.0);
				}
				if (di != 0) {
					i += di;
					v = di < 0 ? std::max(0.0, v - 1.0) : std::min(1.0, v + 1.0);
				}
				patch = &patchOf(i, j);
			}
			const double uc = std::clamp(u, 0.0, 1.0);
			const double vc = std::clamp(std::clamp(v, i == 0 ? -1e9 : 0.0, i == rows - 1 ? 1e9 : 1.0), -3.0, 4.0);
			const bool inside = converged && uc == u && vc == v;
			u = uc;
			v = vc;
			const Eigen::Vector3d foot = patch->at(u, v);
			double dist;
			if (inside) {
				/* The foot is the closest point: q - foot lies along the normal there, so D is
				 * its length, signed by the side of the patch q is on. */
				const Eigen::Vector3d off = q - foot;
				dist = off.dot(patch->outward) < 0 ? -off.norm() : off.norm();
			} else {
				Eigen::Vector3d normal = patch->du(v).cross(patch->dv(u));
				const Eigen::Vector3d outward = foot - sec.origin[i] -
								(foot - sec.origin[i]).dot(sec.tangent[i]) * sec.tangent[i];
				if (normal.dot(outward) < 0)
					normal = -normal;
				const double nn = normal.norm();
				dist = nn > 0 ? (q - foot).dot(normal) / nn : (q - foot).norm();
			}
			const std::vector<Eigen::Vector2d> &dev = j < seam ? right : left;
			const Eigen::Vector2d &A = dev[i * stride + j], &B = dev[i * stride + j + 1],
					      &C = dev[(i + 1) * stride + j], &E = dev[(i + 1) * stride + j + 1];
			const Eigen::Vector2d xy = (1 - u) * (1 - v) * C + u * (1 - v) * E + (1 - u) * v * A + u * v * B;
			result.x[idx] = static_cast<float>(xy.x());
			result.y[idx] = static_cast<float>(xy.y());
			result.d[idx] = static_cast<float>(dist);
			result.cell[idx] = i * cols + j;
		}
	});
	result.timingsMs["projection"] = msSince(t0);

	/* Projection filter (3.5). */
	t0 = Clock::now();
	/* On all cores, per chunk (a maximum and a count: the same figures in any order). */
	std::vector<float> chunkMax(chunkCount(n, kPointChunk), 0.0f);
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		float m = 0.0f;
		for (size_t k = begin; k < end; k++)
			m = std::max(m, std::abs(result.d[k]));
		chunkMax[ch] = m;
	});
	const double maxAbs = n ? *std::max_element(chunkMax.begin(), chunkMax.end()) : 0.0;
	result.maxAbsD = maxAbs;
	result.gamma.resize(n);
	result.kept.resize(n);
	const float lo = static_cast<float>(options.filterLo), hi = static_cast<float>(options.filterHi);
	std::vector<size_t> chunkKept(chunkMax.size(), 0);
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		const float *__restrict d = result.d.data();
		float *__restrict gamma = result.gamma.data();
		uint8_t *__restrict keptOut = result.kept.data();
		size_t count = 0;
		for (size_t k = begin; k < end; k++) {
			const float g = maxAbs > 0 ? static_cast<float>(std::abs(d[k]) / maxAbs) : 0.0f;
			gamma[k] = g;
			const bool keep = g >= lo && g <= hi;
			keptOut[k] = keep;
			count += keep;
		}
		chunkKept[ch] = count;
	});
	result.pointsKept = std::accumulate(chunkKept.begin(), chunkKept.end(), size_t(0));

	/* Distortion per cell: developed over surface length of the cell's mid-lines. */
	result.distortion.resize(static_cast<size_t>(rows) * cols);
	double sumRow = 0, sumMer = 0;
	DistortionSummary &ds = result.distortionSummary;
	ds.rowMax = ds.meridianMax = 0.0;
	for (int i = 0; i < rows; i++)
		for (int j = 0; j < cols; j++) {
			const Patch patch = patchOf(i, j);
			const std::vector<Eigen::Vector2d> &dev = j < seam ? right : left;
			auto dAt = [&](double u, double v) -> Eigen::Vector2d {
				if (options.method == Method::Paper)
					return (1 - u) * (1 - v) * dev[(i + 1) * stride + j] +
					       u * (1 - v) * dev[(i + 1) * stride + j + 1] +
					       (1 - u) * v * dev[i * stride + j] + u * v * dev[i * stride + j + 1];
				float dd;
				const double phi = kTwoPi * (j + u) / cols - (j < seam ? 0.0 : kTwoPi);
				return developAnalytic(patch.at(u, v), phi, dd);
			};
			const double row3 = (patch.at(1, 0.5) - patch.at(0, 0.5)).norm();
			const double mer3 = (patch.at(0.5, 1) - patch.at(0.5, 0)).norm();
			const double rowD = (dAt(1, 0.5) - dAt(0, 0.5)).norm();
			const double merD = (dAt(0.5, 1) - dAt(0.5, 0)).norm();
			CellDistortion &cd = result.distortion[i * cols + j];
			cd.rowStretch = static_cast<float>(row3 > 1e-12 ? rowD / row3 : 1.0);
			cd.meridianStretch = static_cast<float>(mer3 > 1e-12 ? merD / mer3 : 1.0);
			ds.rowMax = std::max(ds.rowMax, static_cast<double>(cd.rowStretch));
			ds.meridianMax = std::max(ds.meridianMax, static_cast<double>(cd.meridianStretch));
			sumRow += (cd.rowStretch - 1.0) * (cd.rowStretch - 1.0);
			sumMer += (cd.meridianStretch - 1.0) * (cd.meridianStretch - 1.0);
		}
	ds.rowRms = std::sqrt(sumRow / (rows * cols));
	ds.meridianRms = std::sqrt(sumMer / (rows * cols));

	/* Control points back in input coordinates. */
	result.controlPoints.resize(P.size());
	for (size_t k = 0; k < P.size(); k++)
		result.controlPoints[k] = m.rotation.transpose() * P[k] + m.axis.origin;
	result.timingsMs["filter_distortion"] = msSince(t0);
	logger->debug("unfolded {} points: eps {:.3f} mm, meridian {} points, max |D| {:.3f} mm", n,
		      result.epsMm, result.meridianPoints, result.maxAbsD);
	return result;
}

UnfoldResult unfoldCloud(const cloud::PointCloud &cloud, const UnfoldOptions &options)
{
	Unfolder unfolder;
	unfolder.setCloud(cloud);
	return unfolder.run(options);
}

} // namespace relicscan::unfold

#include "relicscan/unfold/unfold.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <future>
#include <map>
#include <mutex>
#include <numeric>
#include <span>

#include <Eigen/Dense>
#include <opencv2/core/utility.hpp>

#include "relicscan/common/fast_math.h"
#include "relicscan/common/log.h"
#include "relicscan/common/parallel.h"
#include "relicscan/unfold/prime_meridian.h"
#include "relicscan/unfold/section_fit.h"
#include "relicscan/unfold/pieces.h"
#include "relicscan/unfold/sherd_faces.h"
#include "base_profile.h"
#include "counting_sort.h"
#include "development.h"
#include "distortion.h"
#include "ends.h"
#include "filter.h"
#include "grid.h"
#include "parts.h"
#include "plan.h"
#include "projection.h"
#include "robust.h"
#include "sections.h"

namespace relicscan::unfold {

namespace {

using Clock = std::chrono::steady_clock;
constexpr double kTwoPi = 2.0 * M_PI;

double msSince(Clock::time_point t0)
{
	return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

} // namespace

const char *guideModeName(GuideMode m)
{
	switch (m) {
	case GuideMode::Axis:
		return "axis";
	case GuideMode::Centerline:
		return "centerline";
	case GuideMode::Meridian:
		return "meridian";
	}
	return "axis";
}

const char *splitModeName(SplitMode m)
{
	switch (m) {
	case SplitMode::Guide:
		return "guide";
	case SplitMode::Meridian:
		return "meridian";
	case SplitMode::Auto:
		return "auto";
	}
	return "guide";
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

namespace {

template<typename Mode, size_t N>
std::optional<Mode> modeNamed(std::string_view name, const Mode (&modes)[N], const char *(*nameOf)(Mode))
{
	for (Mode m : modes)
		if (name == nameOf(m))
			return m;
	return std::nullopt;
}

} // namespace

std::optional<GuideMode> guideModeFromName(std::string_view name)
{
	static constexpr GuideMode kAll[] = {GuideMode::Axis, GuideMode::Centerline, GuideMode::Meridian};
	return modeNamed(name, kAll, guideModeName);
}

std::optional<SplitMode> splitModeFromName(std::string_view name)
{
	static constexpr SplitMode kAll[] = {SplitMode::Guide, SplitMode::Meridian, SplitMode::Auto};
	return modeNamed(name, kAll, splitModeName);
}

std::optional<Method> methodFromName(std::string_view name)
{
	static constexpr Method kAll[] = {Method::Paper, Method::Cylinder, Method::Cone};
	return modeNamed(name, kAll, methodName);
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

/* An allocator whose resize leaves new floats uninitialised (value-initialisation would zero
 * them first, on one core: a per-point array is then written on all of them). */
template<typename T>
struct DefaultInitAllocator : std::allocator<T> {
	template<typename U>
	struct rebind {
		using other = DefaultInitAllocator<U>;
	};
	using std::allocator<T>::allocator;
	template<typename U>
	void construct(U *p) noexcept(std::is_nothrow_default_constructible_v<U>)
	{
		::new (static_cast<void *>(p)) U;
	}
	template<typename U, typename... Args>
	void construct(U *p, Args &&...args)
	{
		::new (static_cast<void *>(p)) U(std::forward<Args>(args)...);
	}
};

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
	int bucketOf(double z) const
	{
		return std::clamp(static_cast<int>(std::floor((z - cyl.zMin) / bucketWidth)), 0, kBuckets - 1);
	}
	std::pair<size_t, size_t> zRange(double lo, double hi) const
	{
		if (hi < cyl.zMin || lo > cyl.zMax)
			return {0, 0};
		return {bucketStart[bucketOf(lo)], bucketStart[bucketOf(hi) + 1]};
	}
	double meanRadius = 0.0;

	bool haveGuide = false;
	GuideCurve guide;

	std::map<std::string, SectionFitResult> sectionCache;
	std::mutex sectionMutex; // the sections are fitted in parallel

	/* The flat ends inside the wall (cyl.appendage 2 + their index), found with the axis. */
	std::vector<EndLevel> ends;
	/* The smooth profile r0(z) of the relief (see prepareSmoothProfile), tabulated. */
	/* findAppendages' sections: per slab of height, the first and second harmonics of the radius
	 * (an oval's shape), taken out before the profile is fitted. */
	std::vector<std::array<float, 4>> slabHarmonics;
	std::vector<float> slabRadius; // the slabs' mean radius (0: no fit)
	double slabZ0 = 0.0, slabStep = 1.0;
	/* A flat base at the bottom: its plane's top (findBottomBaseTop; -inf without one). Its
	 * points are left out of the slabs' models and the smooth profile: the base's ring near
	 * the wall is as far out as the wall's foot, and it outnumbers the wall in its slab. */
	double bottomBaseTop = -HUGE_VAL;
	bool haveProfile = false;
	/* Per-point scratch of run(), kept so that a re-render touches no fresh memory. */
	std::vector<uint8_t> scratchBeyond, scratchSlab;
	std::vector<float> profileR, profileSlope;
	double profileZ0 = 0.0, profileInvStep = 1.0;
	/* Per point, what the relief needs of the profile (it depends on the axis only, not on the
	 * dial): r - r0(z), and 1 / sqrt(1 + r0'(z)^2) (the profile's normal to the radius). */
	std::vector<float, DefaultInitAllocator<float>> profileOff, profileInvNorm;

	/* A fragment (the cloud covers less than three quarters of the circle about the axis): its
	 * arc's middle angle and its faces (found with the axis), and the interior face's own
	 * Unfolder (its points alone, about the same axis). An Unfolder of one face (the interior's)
	 * has oneFace set: its faces are not looked for again, and its meridian's middle is
	 * givenMiddleRad, the exterior's. */
	bool fragment = false, oneFace = false;
	double fragmentArcDeg = 360.0, fragmentMiddleRad = 0.0, givenMiddleRad = 0.0;
	std::vector<uint8_t> faces;
	size_t faceCounts[3] = {0, 0, 0};
	std::vector<uint32_t> interiorIndex;
	std::unique_ptr<Unfolder> interior;
	void prepareFragment(size_t n);
	/* Whether the cloud is a fragment (less than 3/4 of the circle, one piece around the axis,
	 * or one face), and the refusal of two pieces scanned together. */
	Status decideFragment(const std::vector<uint8_t> &bins, double coverage);
	void measureThickness(UnfoldResult &result) const;

	Status prepareAxis(const AxisOptions &options, bool flip, std::map<std::string, double> &timings);
	bool axisFlip = false;
	Orientation orientation = Orientation::Input;
	/* findAppendages' steps, in order. */
	struct AppendageSlabs;
	void findAppendages();
	void findInteriorEndsStage(std::vector<uint8_t> &flags);
	void assignSlabs(AppendageSlabs &s, const std::vector<uint8_t> &flags);
	void sampleSlab(const AppendageSlabs &s, int sl, std::vector<std::array<double, 6>> &X,
			std::vector<double> &y) const;
	void fitSlabModels(AppendageSlabs &s);
	std::vector<std::vector<uint32_t>> pointsBeyondCut(const AppendageSlabs &s) const;
	void keepDecoration(AppendageSlabs &s, std::vector<uint8_t> &flags,
			    const std::vector<std::vector<uint32_t>> &found) const;
	void growAppendages(AppendageSlabs &s, std::vector<uint8_t> &flags) const;
	void prepareSmoothProfile();
	void smoothProfileSamples(double step, std::vector<double> &zs, std::vector<double> &rs,
				  std::vector<double> *arcs = nullptr) const;
	double findBottomBaseTop() const;
	Status prepareCenterline();
	bool refineBaseCorner(double angleRad, const Eigen::Vector2d &base0, const Eigen::Vector2d &base1,
			      const Eigen::Vector2d &corner, const Eigen::Vector2d &wallDir, BaseCorner &out) const;
	SectionFitResult sectionFit(const Eigen::Vector3d &o, const Eigen::Vector3d &t,
				    const Eigen::Vector3d &e1, const Eigen::Vector3d &e2, double halfWidth,
				    bool axisGuide, const SectionFitOptions &fo);

	/* The stages of run() over one plan (plan.h), in order. */
	std::future<void> startSmoothProfile(const UnfoldPlan &plan);
	Status planMeridian(UnfoldPlan &plan, double epsMm);
	Status planBase(UnfoldPlan &plan, SplitMode askedSplit);
	std::vector<double> baseRowHeights(const UnfoldPlan &plan) const;
	void planControlGrid(UnfoldPlan &plan, int fourierOrder, std::future<void> &profileJob);
	double smoothRadiusAt(double z) const;
	void planRelief(UnfoldPlan &plan, std::future<void> &profileJob);
	ProjectionResult projectStage(const UnfoldPlan &plan);
	Parts partsStage(const UnfoldPlan &plan, std::span<float> relief) const;
};

namespace {

bool sameAxisOptions(const AxisOptions &a, const AxisOptions &b)
{
	return a.mode == b.mode && a.point == b.point && a.direction == b.direction &&
	       a.samplePoints == b.samplePoints && a.maxScatter == b.maxScatter &&
	       a.minInlierShare == b.minInlierShare && a.minCoverage == b.minCoverage &&
	       a.found.has_value() == b.found.has_value() &&
	       (!a.found || (a.found->origin == b.found->origin && a.found->direction == b.found->direction &&
			     a.found->sdDeg == b.found->sdDeg && a.found->sdMm == b.found->sdMm));
}

} // namespace

Status Unfolder::Impl::prepareAxis(const AxisOptions &options, bool flip, std::map<std::string, double> &timings)
{
	if (haveAxis && sameAxisOptions(options, axisKey) && flip == axisFlip)
		return {};
	auto t0 = Clock::now();
	haveAxis = false;
	haveGuide = false;
	sectionCache.clear();
	axis = estimateAxis(cloud.points, options, cloud.normals);
	if (!axis.status.ok())
		return axis.status;
	/* Which way up: a sherd's rim up, else the input's +Z; --flip turns it over. */
	orientation = orientAxis(cloud.points, axis, flip);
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
		/* The frame and the arrays as locals: R and o were reloaded through their references
		 * after every coordinate stored (a float store may alias them). */
		const Eigen::Matrix3f Rl = R;
		const Eigen::Vector3f ol = o;
		const Eigen::Vector3f *const in = cloud.points.data();
		float *const ax = cyl.x.data(), *const ay = cyl.y.data(), *const az = cyl.z.data();
		for (size_t i = begin; i < end; i++) {
			const Eigen::Vector3f a = Rl * (in[i] - ol);
			ax[i] = a.x();
			ay[i] = a.y();
			az[i] = a.z();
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
	/* A fragment's axis is found as one (estimateAxis: from its normals and profile); a cloud
	 * that still covers less than three quarters of the circle about an axis the estimation
	 * took for a whole vessel's is refused, saying how much it covers and that --axis gives
	 * one. */
	if (options.mode == AxisMode::Auto && coverage < options.minCoverage && !axis.fragment) {
		char buf[320];
		std::snprintf(buf, sizeof(buf),
			      "the cloud covers only %.0f degrees around the axis found (a sherd or a partial scan): its "
			      "axis cannot be estimated from it; give it with --axis X,Y,Z,DX,DY,DZ",
			      coverage * 360.0);
		return {StatusCode::NotRotational, buf};
	}
	const double area = std::max(coverage * kTwoPi * meanRadius * std::max(zMax - zMin, 1e-3), 1e-6);
	cyl.spacingMm = std::sqrt(area / std::max<size_t>(n, 1));
	if (Status st = decideFragment(bins, coverage); !st.ok())
		return st;
	if (fragment) {
		prepareFragment(n);
		/* The exterior's spacing (the interior and the break faces are not on it). */
		cyl.spacingMm = std::sqrt(area / std::max<size_t>(faceCounts[0], 1));
	} else {
		faces.clear();
		interior.reset();
		interiorIndex.clear();
	}

	bucketWidth = std::max((zMax - zMin) / kBuckets, 1e-9);
	zOrder.resize(n);
	bucketStart = countingSort(
		n, kBuckets,
		[&](size_t i) { return std::clamp(static_cast<int>((cyl.z[i] - zMin) / bucketWidth), 0, kBuckets - 1); },
		[&](size_t i, uint32_t at) { zOrder[at] = static_cast<uint32_t>(i); });

	timings["axis"] = msSince(t0);
	t0 = Clock::now();
	if (!fragment) {
		findAppendages();
	} else {
		/* A fragment's slabs are arcs, which the slabs' section model (harmonics of the angle)
		 * fits to anything, relief included: its appendages and ends are not looked for (a
		 * sherd's lug stays in its development, as decoration does). */
		cyl.appendage.clear();
		ends.clear();
		bottomBaseTop = -HUGE_VAL;
		slabHarmonics.clear();
		slabRadius.clear();
	}
	haveProfile = false;
	timings["appendages"] = msSince(t0);

	axisKey = options;
	axisFlip = flip;
	haveAxis = true;
	return {};
}

namespace {

/* The uniform cubic B-spline's four basis functions at u (in spans) and the span they start at. */
inline void cubicBasis(double u, int spans, int &span, double b[4])
{
	span = std::clamp(static_cast<int>(u), 0, spans - 1);
	const double t = u - span, t2 = t * t, t3 = t2 * t, s = 1.0 - t;
	b[0] = s * s * s / 6.0;
	b[1] = (3 * t3 - 6 * t2 + 4) / 6.0;
	b[2] = (-3 * t3 + 3 * t2 + 3 * t + 1) / 6.0;
	b[3] = t3 / 6.0;
}

/* The spline's value at u and its slope per mm (step: the span's length in mm). */
double evaluateSpline(const Eigen::VectorXd &coef, int spans, double step, double u, double &slope)
{
	int span;
	double b[4];
	cubicBasis(u, spans, span, b);
	const double t = u - span, s = 1.0 - t;
	const double d[4] = {-0.5 * s * s, 0.5 * (3 * t * t - 4 * t), 0.5 * (-3 * t * t + 2 * t + 1), 0.5 * t * t};
	double v = 0.0;
	slope = 0.0;
	for (int q = 0; q < 4; q++) {
		v += b[q] * coef(span + q);
		slope += d[q] * coef(span + q);
	}
	slope /= step;
	return v;
}

/* The scatter of the points about the surface they sample, the decoration's and the profile's
 * shape left out: each residual less the median of its cell (cellMm x cellMm of height and arc),
 * 1.4826 times the median of their absolute values, over the cells of 5 samples or more; 0 when
 * too few cells have them. zMm and arcMm: the samples' height and arc about the axis. And the
 * wander of the radius along the arc, which a profile of the height alone does not model (an
 * oval, a hand-made wall): per row of cells (one height) the robust scale of its cells' medians,
 * the median over the rows (a row of stamps is one row of many). */
double scatterAboutCells(const std::vector<double> &zMm, std::span<const double> arcMm, const std::vector<double> &res,
			 double cellMm, double &alongArc)
{
	alongArc = 0.0;
	const size_t m = res.size();
	double zLo = 1e300, aLo = 1e300, aHi = -1e300;
	for (size_t k = 0; k < m; k++) {
		zLo = std::min(zLo, zMm[k]);
		aLo = std::min(aLo, arcMm[k]);
		aHi = std::max(aHi, arcMm[k]);
	}
	const int64_t across = static_cast<int64_t>((aHi - aLo) / cellMm) + 1;
	std::vector<std::pair<int64_t, double>> cells(m);
	for (size_t k = 0; k < m; k++)
		cells[k] = {static_cast<int64_t>((zMm[k] - zLo) / cellMm) * across + static_cast<int64_t>((arcMm[k] - aLo) / cellMm),
			    res[k]};
	std::sort(cells.begin(), cells.end());
	std::vector<double> within, cell, rowMedians, rowScales;
	within.reserve(m);
	int64_t row = -1;
	auto endRow = [&] {
		if (rowMedians.size() >= 4)
			rowScales.push_back(robustScale(rowMedians));
		rowMedians.clear();
	};
	for (size_t b = 0; b < m;) {
		size_t e = b;
		while (e < m && cells[e].first == cells[b].first)
			e++;
		if (cells[b].first / across != row) {
			endRow();
			row = cells[b].first / across;
		}
		if (e - b >= 5) {
			cell.clear();
			for (size_t k = b; k < e; k++)
				cell.push_back(cells[k].second);
			const double med = medianInPlace(cell);
			rowMedians.push_back(med);
			for (size_t k = b; k < e; k++)
				within.push_back(std::abs(cells[k].second - med));
		}
		b = e;
	}
	endRow();
	if (within.size() < 100)
		return 0.0;
	if (!rowScales.empty())
		alongArc = medianInPlace(rowScales);
	return 1.4826 * medianInPlace(within);
}

/* The robust fit of the profile's spline to samples (zs in spans, rs radii): from the 75th
 * percentile of each span, three Huber then seven Tukey iterations of weighted least squares.
 * With the samples' arcs (a fragment): the Tukey's scale halves every iteration from the
 * residuals' down to the points' own scatter about the surface (scatterAboutCells), and runs
 * until the spline settles (at most 20 iterations). The residuals' spread holds the decoration
 * itself (a quarter of an incised sherd's points lie 0.1 mm or more off its smooth surface), so
 * a scale from it keeps the incisions' and cordons' points in the fit, and the spline bent into
 * them by 0.1 to 0.2 mm; at the points' scatter they weigh nothing, and the spline bridges them
 * on the plain wall either side. */
Eigen::VectorXd fitProfileSpline(const std::vector<double> &zs, const std::vector<double> &rs, int spans,
				 std::span<const double> arcMm = {}, double stepMm = 1.0)
{
	const size_t m = zs.size();
	const int coeffs = spans + 3;
	/* The start: the 75th percentile of each span, as the spline's coefficients. */
	std::vector<std::vector<double>> perSpan(spans);
	for (size_t k = 0; k < m; k++)
		perSpan[std::clamp(static_cast<int>(zs[k]), 0, spans - 1)].push_back(rs[k]);
	Eigen::VectorXd coef = Eigen::VectorXd::Zero(coeffs);
	std::vector<double> level(spans, 0.0);
	double last = 0.0;
	for (int sp = 0; sp < spans; sp++) {
		if (!perSpan[sp].empty()) {
			auto &v = perSpan[sp];
			std::nth_element(v.begin(), v.begin() + v.size() * 3 / 4, v.end());
			last = v[v.size() * 3 / 4];
		}
		level[sp] = last;
	}
	for (int c = 0; c < coeffs; c++)
		coef(c) = level[std::clamp(c - 1, 0, spans - 1)];
	std::vector<double> res(m);
	const double minScale = 0.005; // mm: a noiseless synthetic surface still gets finite weights
	/* Each sample's span and basis, once (the heights do not change between iterations). */
	std::vector<int> spanOf(m);
	std::vector<std::array<double, 4>> basisOf(m);
	for (size_t k = 0; k < m; k++)
		cubicBasis(zs[k], spans, spanOf[k], basisOf[k].data());
	std::vector<double> band(static_cast<size_t>(coeffs) * 4), rhs(coeffs);
	const bool toScatter = arcMm.size() == m;
	double floorScale = minScale, annealed = 0.0;
	for (int it = 0; it < (toScatter ? 23 : 10); it++) {
		for (size_t k = 0; k < m; k++) {
			const double *bk = basisOf[k].data();
			const int span = spanOf[k];
			double v = 0.0;
			for (int q = 0; q < 4; q++)
				v += bk[q] * coef(span + q);
			res[k] = rs[k] - v;
		}
		double sigma = std::max(robustScale(res), minScale);
		if (toScatter && it >= 3) {
			if (it == 3) {
				std::vector<double> zMm(m);
				for (size_t k = 0; k < m; k++)
					zMm[k] = zs[k] * stepMm;
				double alongArc = 0.0;
				const double scatter = scatterAboutCells(zMm, arcMm, res, 2.0, alongArc);
				floorScale = std::max({minScale, scatter, alongArc});
				annealed = sigma;
			}
			annealed = std::max(floorScale, 0.5 * annealed);
			sigma = std::min(sigma, annealed);
		}
		/* The normal equations are banded (4 basis functions a sample): their lower band
		 * (LDLT reads the lower triangle) summed in flat arrays, entry by entry in the
		 * samples' order as into the matrix. */
		std::fill(band.begin(), band.end(), 0.0);
		std::fill(rhs.begin(), rhs.end(), 0.0);
		for (size_t k = 0; k < m; k++) {
			double wk;
			if (it < 3) {
				const double kk = 1.345 * sigma;
				wk = std::abs(res[k]) <= kk ? 1.0 : kk / std::abs(res[k]);
			} else {
				const double u = res[k] / (4.685 * sigma);
				wk = std::abs(u) < 1.0 ? (1 - u * u) * (1 - u * u) : 0.0;
			}
			if (wk == 0.0)
				continue;
			/* The surface is sampled by area, so an oval section has more points where its
			 * radius is larger: 1 / r weighs the angles evenly (the mean radius of the
			 * section, as the sections' fits have it). */
			wk /= std::max(rs[k], 1e-3);
			const int span = spanOf[k];
			const double *bb = basisOf[k].data();
			double *bandRow = &band[static_cast<size_t>(span) * 4];
			for (int p = 0; p < 4; p++) {
				rhs[span + p] += wk * bb[p] * rs[k];
				/* A(span + p, span + q), q <= p, at band[(span + q) * 4 + p - q]. */
				for (int q = 0; q <= p; q++)
					bandRow[q * 4 + p - q] += wk * bb[p] * bb[q];
			}
		}
		Eigen::MatrixXd A = Eigen::MatrixXd::Zero(coeffs, coeffs);
		Eigen::VectorXd b(coeffs);
		for (int c = 0; c < coeffs; c++) {
			b(c) = rhs[c];
			for (int d = 0; d < 4 && c + d < coeffs; d++)
				A(c + d, c) = A(c, c + d) = band[static_cast<size_t>(c) * 4 + d];
		}
		A.diagonal().array() += 1e-6 * (A.diagonal().maxCoeff() + 1e-12);
		const Eigen::VectorXd next = A.ldlt().solve(b);
		if (!next.allFinite())
			break;
		const double moved = (next - coef).cwiseAbs().maxCoeff();
		coef = next;
		/* Settled at the points' scatter: a micrometre. */
		if (toScatter && it >= 9 && sigma <= floorScale && moved < 1e-3)
			break;
	}
	return coef;
}

} // namespace

double Unfolder::Impl::findBottomBaseTop() const
{
	/* The points of the lowest 5 mm within 60 % of that height's outer radius (its 95th
	 * percentile): when they lie on one plane at the bottom (a robust scale of their heights
	 * under 0.25 mm, their median within max(1 mm, 5 sigmas) of the lowest point) and are a fifth
	 * of that height's points or more, they are a flat base, whose plane reaches out to the
	 * wall's foot. Its top: 5 robust sigmas (at least 0.05 mm) over the median; -inf without one
	 * (a round bottom, a foot ring, an open end). */
	const size_t n = cyl.size();
	const size_t stride = std::max<size_t>(1, n / 40000);
	const double zLow = cyl.zMin + 5.0;
	std::vector<double> radii;
	for (size_t i = 0; i < n; i += stride)
		if (cyl.z[i] < zLow)
			radii.push_back(cyl.r[i]);
	if (radii.size() < 100)
		return -HUGE_VAL;
	std::nth_element(radii.begin(), radii.begin() + radii.size() * 95 / 100, radii.end());
	const double inside = 0.6 * radii[radii.size() * 95 / 100];
	std::vector<double> zs;
	for (size_t i = 0; i < n; i += stride)
		if (cyl.z[i] < zLow && cyl.r[i] < inside)
			zs.push_back(cyl.z[i]);
	if (zs.size() < 50 || zs.size() < radii.size() / 5)
		return -HUGE_VAL;
	const double scale = robustScale(zs);
	const double median = medianInPlace(zs);
	if (!(scale < 0.25) || median - cyl.zMin > std::max(1.0, 5.0 * scale))
		return -HUGE_VAL;
	return median + std::max(5.0 * scale, 0.05);
}

void Unfolder::Impl::smoothProfileSamples(double step, std::vector<double> &zs, std::vector<double> &rs,
					  std::vector<double> *arcs) const
{
	/* The outer wall's points (every stride-th: a spline of tens of coefficients), their height
	 * in spans and their radius with the slab's oval harmonics taken out; a lid or a base far
	 * inside its slab's wall left out. */
	const size_t n = cyl.size();
	const bool haveInward = cyl.inward.size() == n, haveAppendage = cyl.appendage.size() == n;
	const size_t stride = std::max<size_t>(1, n / 20000);
	const double baseTop = bottomBaseTop;
	for (size_t i = 0; i < n; i += stride) {
		if ((haveInward && cyl.inward[i]) || (haveAppendage && cyl.appendage[i]))
			continue;
		/* On a flat base's plane (its ring near the wall is as far out as the wall's foot): the
		 * base is not the wall's profile, whose lowest span then follows the wall above it. */
		if (cyl.z[i] < baseTop)
			continue;
		zs.push_back((cyl.z[i] - cyl.zMin) / step);
		double r = cyl.r[i];
		if (!slabHarmonics.empty() && r > 0.0) {
			const int sl = std::clamp(static_cast<int>((cyl.z[i] - slabZ0) / slabStep), 0,
						  static_cast<int>(slabHarmonics.size()) - 1);
			/* A lid or a base in the slab, far inside its wall: not the profile. */
			if (slabRadius[sl] > 0.0f && r < slabRadius[sl] - std::max(3.0 * std::max(1.5, 4.0 * cyl.spacingMm), 0.1 * slabRadius[sl])) {
				zs.pop_back();
				continue;
			}
			const auto &hm = slabHarmonics[sl];
			const double c = cyl.x[i] / r, sn = cyl.y[i] / r;
			r -= hm[0] * c + hm[1] * sn + hm[2] * (2 * c * c - 1) + hm[3] * (2 * sn * c);
		}
		rs.push_back(r);
		if (arcs)
			arcs->push_back(std::remainder(static_cast<double>(cyl.theta[i]) - fragmentMiddleRad, kTwoPi) * meanRadius);
	}
}

Status Unfolder::Impl::decideFragment(const std::vector<uint8_t> &bins, double coverage)
{
	/* A fragment is one piece around the axis: its empty bins are one gap (at least 80 % of
	 * them). A partial scan of a whole vessel from views far apart (two patches facing each
	 * other) is not: it is unfolded as a whole vessel's, as before. */
	int emptyBins = 0, largestGap = 0;
	for (int start = 0, run = 0; start < 2 * 360; start++) {
		run = bins[start % 360] ? 0 : run + 1;
		largestGap = std::max(largestGap, std::min(run, 360));
	}
	emptyBins = static_cast<int>(std::count(bins.begin(), bins.end(), 0));
	const bool onePiece = emptyBins == 0 || largestGap >= 0.8 * emptyBins;
	fragment = coverage < 0.75 && (onePiece || oneFace);
	/* A fragment is one piece: two sherds scanned together (points more than a few millimetres
	 * apart, each with 5 % of the cloud or more) are refused, saying so, before anything is
	 * written. */
	if (fragment && !oneFace) {
		PiecesOptions po;
		po.cellMm = std::max(4.0, 4.0 * cyl.spacingMm);
		const PiecesResult pr = findPieces(cloud.points, po);
		if (pr.pieces > 1) {
			std::string sizes;
			for (size_t k = 0; k < pr.sizes.size() && k < 4; k++)
				sizes += (k ? ", " : "") + std::to_string(pr.sizes[k] * cloud.size() / std::max<size_t>(pr.samplePoints, 1));
			char buf[320];
			std::snprintf(buf, sizeof(buf),
				      "the cloud holds %d separate pieces (about %s points, more than %.0f mm apart): "
				      "unfold one piece at a time (crop the others away)",
				      pr.pieces, sizes.c_str(), po.cellMm);
			return {StatusCode::BadInput, buf};
		}
	}
	return {};
}

void Unfolder::Impl::prepareFragment(size_t n)
{
	/* The fragment's arc about the axis: the circle less its largest gap (half-degree bins); its
	 * middle, the gap's opposite. */
	constexpr int kArcBins = 720;
	std::vector<uint8_t> bins(kArcBins, 0);
	for (size_t i = 0; i < n; i++)
		bins[std::clamp(static_cast<int>((cyl.theta[i] + M_PI) / kTwoPi * kArcBins), 0, kArcBins - 1)] = 1;
	int gap = 0, gapEnd = 0;
	if (std::count(bins.begin(), bins.end(), 1) > 0) {
		for (int start = 0, run = 0; start < 2 * kArcBins; start++) {
			run = bins[start % kArcBins] ? 0 : run + 1;
			if (run > gap && run <= kArcBins) {
				gap = run;
				gapEnd = start; // the gap's last bin
			}
		}
	}
	fragmentArcDeg = 360.0 * (kArcBins - gap) / kArcBins;
	/* The arc runs from the bin after the gap for (kArcBins - gap) bins. */
	const double arcStart = (gapEnd + 1) % kArcBins, arcBins = kArcBins - gap;
	fragmentMiddleRad = oneFace ? givenMiddleRad
				    : std::remainder((arcStart + 0.5 * arcBins) / kArcBins * kTwoPi - M_PI, kTwoPi);
	axis.fragment = true;
	axis.arcDeg = fragmentArcDeg;
	faceCounts[0] = n;
	faceCounts[1] = faceCounts[2] = 0;
	faces.clear();
	interior.reset();
	interiorIndex.clear();
	if (oneFace)
		return;
	/* The faces (sherd_faces.h): with the input's normals, else PCL's, both read as unoriented
	 * (their sign is not trusted: the station's merged views orient theirs away from the
	 * turntable's axis, so a sherd's inner face would read as outer; the geometry, the side of
	 * the wall's middle, tells the faces instead). */
	const bool given = cloud.hasNormals();
	const std::vector<Eigen::Vector3f> estimated = given ? std::vector<Eigen::Vector3f>{} : estimateNormals(cloud.points);
	FaceOptions fo;
	fo.normalsOriented = false;
	FaceResult found = classifyFaces(cloud.points, given ? cloud.normals : estimated, axis.origin, axis.direction, fo);
	if (!found.status.ok() || found.face.size() != n) {
		log::category("unfold")->warn("the fragment's faces are not told apart ({}): all of it is developed",
					      found.status.message());
		return;
	}
	faces = std::move(found.face);
	faceCounts[0] = found.exterior;
	faceCounts[1] = found.interior;
	faceCounts[2] = found.breaks;
	/* Only the exterior is the wall here: the others are left out of the meridian, the profile
	 * and the fits as an inner wall is. */
	cyl.inward.assign(n, 0);
	for (size_t i = 0; i < n; i++)
		cyl.inward[i] = faces[i] != static_cast<uint8_t>(Face::Exterior);
	/* The interior face's own unfolding: its points alone (and their colours). */
	if (faceCounts[1] < 100)
		return;
	cloud::PointCloud inner;
	inner.points.reserve(faceCounts[1]);
	interiorIndex.reserve(faceCounts[1]);
	for (size_t i = 0; i < n; i++)
		if (faces[i] == static_cast<uint8_t>(Face::Interior)) {
			interiorIndex.push_back(static_cast<uint32_t>(i));
			inner.points.push_back(cloud.points[i]);
			if (cloud.hasColors())
				inner.colors.push_back(cloud.colors[i]);
		}
	interior = std::make_unique<Unfolder>();
	interior->setCloud(std::move(inner));
	interior->impl_->oneFace = true;
	interior->impl_->givenMiddleRad = fragmentMiddleRad;
}

void Unfolder::Impl::measureThickness(UnfoldResult &result) const
{
	/* Each face point's foot on the smooth surface along its normal: the same angle, the height
	 * moved by relief r0' / sqrt(1 + r0'^2) (the profile's normal is (1, -r0') normalised). The
	 * interior's relief averaged over cells of (arc about the middle, foot height), then each
	 * exterior point's thickness its relief less the interior's there (bilinear). */
	const size_t n = cyl.size();
	const std::vector<float> &rel = result.relief;
	if (rel.size() != n || result.part.size() != n || result.kept.size() != n)
		return;
	const bool haveSlope = profileSlope.size() > 2;
	const double last = haveSlope ? static_cast<double>(profileSlope.size() - 1) : 0.0;
	auto foot = [&](size_t i, double &u, double &z) {
		u = std::remainder(static_cast<double>(cyl.theta[i]) - fragmentMiddleRad, kTwoPi);
		z = cyl.z[i];
		if (haveSlope) {
			const double q = std::clamp((z - profileZ0) * profileInvStep, 0.0, last);
			const double k = profileSlope[static_cast<size_t>(q)];
			z += rel[i] * k / std::sqrt(1.0 + k * k);
		}
	};
	const double cell = std::max(2.0 * cyl.spacingMm, 0.5);
	const double rMean = std::max(meanRadius, 1.0);
	const double du = cell / rMean, half = 0.5 * fragmentArcDeg * M_PI / 180.0 + 4.0 * du;
	const int nu = std::max(1, static_cast<int>(std::ceil(2.0 * half / du)));
	const double z0 = cyl.zMin - 2.0 * cell;
	const int nz = std::max(1, static_cast<int>(std::ceil((cyl.zMax - cyl.zMin + 4.0 * cell) / cell)));
	if (static_cast<double>(nu) * nz > 5e7)
		return;
	std::vector<float> sum(static_cast<size_t>(nu) * nz, 0.0f), count(sum.size(), 0.0f);
	for (size_t i = 0; i < n; i++) {
		if (result.part[i] != 4 || !std::isfinite(rel[i]))
			continue;
		double u, z;
		foot(i, u, z);
		const int a = static_cast<int>(std::floor((u + half) / du)), b = static_cast<int>(std::floor((z - z0) / cell));
		if (a < 0 || a >= nu || b < 0 || b >= nz)
			continue;
		sum[static_cast<size_t>(b) * nu + a] += rel[i];
		count[static_cast<size_t>(b) * nu + a] += 1.0f;
	}
	result.thickness.assign(n, std::numeric_limits<float>::quiet_NaN());
	for (size_t i = 0; i < n; i++) {
		if (result.part[i] != 0 || !std::isfinite(rel[i]))
			continue;
		double u, z;
		foot(i, u, z);
		/* Bilinear between the cells' centres, over those with points. */
		const double fu = (u + half) / du - 0.5, fz = (z - z0) / cell - 0.5;
		const int a = static_cast<int>(std::floor(fu)), b = static_cast<int>(std::floor(fz));
		double ws = 0.0, vs = 0.0;
		for (int db = 0; db <= 1; db++)
			for (int da = 0; da <= 1; da++) {
				const int aa = a + da, bb = b + db;
				if (aa < 0 || aa >= nu || bb < 0 || bb >= nz)
					continue;
				const size_t c = static_cast<size_t>(bb) * nu + aa;
				if (count[c] <= 0.0f)
					continue;
				const double w = (da ? fu - a : 1.0 - (fu - a)) * (db ? fz - b : 1.0 - (fz - b));
				ws += w;
				vs += w * sum[c] / count[c];
			}
		if (ws > 0.25)
			result.thickness[i] = static_cast<float>(rel[i] - vs / ws);
	}
}

void Unfolder::Impl::prepareSmoothProfile()
{
	/* The mean radius about the axis as a cubic B-spline of the height (uniform knots 6 mm or
	 * 4 point spacings apart), fitted robustly to the outer wall: from the 75th percentile of
	 * each knot span (above an inner wall), three Huber then three Tukey iterations, so that
	 * grooves, ridges and bands narrower than the knots are left out of it (they are relief) and
	 * the chords of the grid do not enter it. A fragment's down to the points' own scatter
	 * (fitProfileSpline): its rows' radii come from it too (planControlGrid). */
	haveProfile = true;
	profileR.clear();
	profileSlope.clear();
	const size_t n = cyl.size();
	const double height = cyl.zMax - cyl.zMin;
	if (!(height > 0.0) || n < 100)
		return;
	const double h = std::max({6.0, 4.0 * cyl.spacingMm, height / 80.0});
	const int spans = std::max(1, static_cast<int>(std::ceil(height / h)));
	const double step = height / spans;
	std::vector<double> zs, rs, arcs;
	smoothProfileSamples(step, zs, rs, fragment ? &arcs : nullptr);
	if (zs.size() < 50)
		return;
	const Eigen::VectorXd coef = fitProfileSpline(zs, rs, spans, arcs, step);
	auto evaluate = [&](double u, double &slope) { return evaluateSpline(coef, spans, step, u, slope); };
	constexpr int kTable = 4096;
	profileR.resize(kTable + 1);
	profileSlope.resize(kTable + 1);
	profileZ0 = cyl.zMin;
	profileInvStep = kTable / height;
	for (int k = 0; k <= kTable; k++) {
		double slope;
		profileR[k] = static_cast<float>(evaluate(static_cast<double>(k) / kTable * spans, slope));
		profileSlope[k] = static_cast<float>(slope);
	}
	/* The normal factor tabulated too and interpolated like r0 (no square root and division per
	 * point: the relief moves by 3e-8 mm on the bench jar, 0.23 um on the YCB tomato can where
	 * the profile turns into its lids). */
	std::vector<float> invNorm(kTable + 1);
	for (int k = 0; k <= kTable; k++)
		invNorm[k] = static_cast<float>(1.0 / std::sqrt(1.0 + double(profileSlope[k]) * profileSlope[k]));
	profileOff.resize(n);
	profileInvNorm.resize(n);
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t) {
		const double last = static_cast<double>(profileR.size() - 1);
		for (size_t i = begin; i < end; i++) {
			const double u = std::clamp((cyl.z[i] - profileZ0) * profileInvStep, 0.0, last);
			const size_t q = std::min(profileR.size() - 2, static_cast<size_t>(u));
			const double fu = u - q;
			const double r0 = profileR[q] + fu * (profileR[q + 1] - profileR[q]);
			profileOff[i] = static_cast<float>(cyl.r[i] - r0);
			profileInvNorm[i] = static_cast<float>(invNorm[q] + fu * (invNorm[q + 1] - invNorm[q]));
		}
	});
}

namespace {

constexpr int kSlabTerms = 6;
constexpr uint8_t kNoSlab = 255;

/* The slabs' section model's terms for point i of the cylindrical cloud, about height zc: 1, the
 * height, the first and second harmonics of the angle. */
inline void slabDesignRow(const CylindricalCloud &cyl, uint32_t i, double zc, double *x)
{
	const double c = cyl.x[i] / cyl.r[i], s = cyl.y[i] / cyl.r[i];
	x[0] = 1.0;
	x[1] = cyl.z[i] - zc;
	x[2] = c;
	x[3] = s;
	x[4] = 2 * c * c - 1;
	x[5] = 2 * s * c;
}

/* Leaves out of a slab's samples those beyond the cut from a fit of the radius and slope alone,
 * when they cover at most 14 of 36 bins: two handles opposite each other are a second harmonic,
 * which a model fitted to every point follows (not an oval all round). */
void dropOutlyingSamples(std::vector<std::array<double, kSlabTerms>> &X, std::vector<double> &y, double gap)
{
	const size_t ns = X.size();
	std::vector<std::array<double, 2>> X0(ns);
	for (size_t q = 0; q < ns; q++)
		X0[q] = {X[q][0], X[q][1]};
	double sigma0 = 0.0;
	std::vector<double> res0;
	const Eigen::Vector2d c0 = robustLinearFit<2>(X0, y, 0.01 * gap, res0, sigma0);
	const double cut0 = std::max({2.0 * gap, 0.04 * c0(0), 5.0 * sigma0});
	std::array<uint8_t, 36> bins0{};
	std::vector<uint8_t> out(ns, 0);
	size_t nOut = 0;
	for (size_t q = 0; q < ns; q++)
		if (res0[q] > cut0) {
			out[q] = 1;
			nOut++;
			bins0[std::clamp(static_cast<int>((std::atan2(X[q][3], X[q][2]) + M_PI) / kTwoPi * 36.0), 0, 35)] = 1;
		}
	if (nOut > 0 && std::count(bins0.begin(), bins0.end(), 1) <= 14 && ns - nOut >= 40) {
		std::vector<std::array<double, kSlabTerms>> Xk;
		std::vector<double> yk;
		for (size_t q = 0; q < ns; q++)
			if (!out[q]) {
				Xk.push_back(X[q]);
				yk.push_back(y[q]);
			}
		X = std::move(Xk);
		y = std::move(yk);
	}
}

} // namespace

/* findAppendages' slabs of height and their section models. */
struct Unfolder::Impl::AppendageSlabs {
	int slabs = 0;
	double step = 1.0, gap = 1.5;
	std::vector<size_t> slabCount;   // the points in each slab
	bool allInSlabs = false;         // every point is in a slab
	std::vector<std::array<double, 7>> model; // per slab: the 6 terms' coefficients, sigma
	std::vector<uint8_t> fitted;
	std::vector<std::array<uint8_t, 36>> bins; // per slab: the angular bins of its appendage points
	std::vector<size_t> counts;      // per slab: its appendage points
};

void Unfolder::Impl::findInteriorEndsStage(std::vector<uint8_t> &flags)
{
	/* The flat ends inside the wall first (ends.h): a can's recessed lid outnumbers the wall in
	 * its slab, so they are left out of the slabs' fits (and, flagged 2 + their index, of the
	 * meridian, the profile and the sections' fits). */
	EndsOptions eo;
	eo.spacingMm = cyl.spacingMm;
	eo.zMin = cyl.zMin;
	eo.zMax = cyl.zMax;
	EndsResult found = findInteriorEnds(cyl.r, cyl.theta, cyl.z, {}, eo);
	ends = std::move(found.levels);
	if (!ends.empty())
		for (size_t i = 0; i < cyl.size(); i++)
			if (found.level[i])
				flags[i] = static_cast<uint8_t>(1 + found.level[i]);
}

void Unfolder::Impl::assignSlabs(AppendageSlabs &s, const std::vector<uint8_t> &flags)
{
	/* Each point's slab (kNoSlab: none, or on the axis), in one pass over the arrays in order: a
	 * slab's points are then told by one byte each, not by their height read in the z order. */
	static_assert(240 < kNoSlab);
	const size_t n = cyl.size();
	const int slabs = s.slabs;
	const double step = s.step;
	std::vector<uint8_t> &slabOf = scratchSlab;
	slabOf.resize(n);
	const size_t chunks = chunkCount(n, kPointChunk);
	std::vector<std::vector<uint32_t>> chunkSlabCount(chunks, std::vector<uint32_t>(slabs, 0));
	const double zMin = cyl.zMin, invStep = 1.0 / step;
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		/* Locals: a byte stored to slabOf may alias anything captured by reference. */
		uint32_t *const count = chunkSlabCount[ch].data();
		const float *const pz = cyl.z.data(), *const pr = cyl.r.data();
		const uint8_t *const flag = flags.data();
		uint8_t *const slabOut = slabOf.data();
		const double z0 = zMin, dz = step, invDz = invStep, baseTop = bottomBaseTop;
		const int last = slabs - 1;
		for (size_t i = begin; i < end; i++) {
			const double z = pz[i];
			/* A guess (a product, not a division); the steps below make it exact. */
			int sl = std::clamp(static_cast<int>((z - z0) * invDz), 0, last);
			/* The slab whose [lo, lo + step) holds z (the last one also takes its top). */
			while (sl > 0 && z < z0 + sl * dz)
				sl--;
			while (sl < last && !(z < (z0 + sl * dz) + dz))
				sl++;
			const bool in = z >= z0 + sl * dz && pr[i] > 0.0f && flag[i] == 0 && z >= baseTop;
			slabOut[i] = in ? static_cast<uint8_t>(sl) : kNoSlab;
			count[sl] += in;
		}
	});
	s.slabCount.assign(slabs, 0);
	for (const auto &count : chunkSlabCount)
		for (int sl = 0; sl < slabs; sl++)
			s.slabCount[sl] += count[sl];
	s.allInSlabs = std::accumulate(s.slabCount.begin(), s.slabCount.end(), size_t(0)) == n;
}

void Unfolder::Impl::sampleSlab(const AppendageSlabs &s, int sl, std::vector<std::array<double, kSlabTerms>> &X,
				std::vector<double> &y) const
{
	/* Every stride-th of the slab's points in z order. When every point is in a slab, a bucket
	 * strictly inside the slab's holds only its points: only the two end buckets are read point
	 * by point (each sample is checked; the walk over all is the fallback). */
	const std::vector<uint8_t> &slabOf = scratchSlab;
	const double lo = cyl.zMin + sl * s.step, hi = lo + s.step, zc = lo + 0.5 * s.step;
	const size_t stride = std::max<size_t>(1, s.slabCount[sl] / 600); // a 6-term model: 600 samples are plenty
	const size_t ns = (s.slabCount[sl] + stride - 1) / stride;
	X.resize(ns);
	y.resize(ns);
	size_t m = 0;
	auto take = [&](uint32_t i) {
		slabDesignRow(cyl, i, zc, X[m].data());
		y[m] = cyl.r[i];
		m++;
	};
	auto walk = [&](size_t b, size_t e, size_t &member, bool check) {
		for (size_t k = b; k < e && m < ns; k++) {
			const uint32_t i = zOrder[k];
			if (check && slabOf[i] != sl)
				continue;
			if (member++ % stride == 0)
				take(i);
		}
	};
	const int q0 = bucketOf(lo), q1 = bucketOf(hi);
	bool exact = s.allInSlabs;
	size_t member = 0;
	for (int q = q0; q <= q1 && exact && m < ns; q++) {
		const size_t b = bucketStart[q], e = bucketStart[q + 1];
		if (q == q0 || q == q1) {
			walk(b, e, member, true);
			continue;
		}
		for (size_t at = (member + stride - 1) / stride * stride; at < member + (e - b) && m < ns; at += stride) {
			const uint32_t i = zOrder[b + (at - member)];
			if (slabOf[i] != sl) {
				exact = false;
				break;
			}
			take(i);
		}
		member += e - b;
	}
	if (!exact || m != ns) {
		const auto [b, e] = zRange(lo, hi);
		m = 0;
		member = 0;
		walk(b, e, member, true);
	}
}

void Unfolder::Impl::fitSlabModels(AppendageSlabs &s)
{
	/* Each slab's model from an even stride of its points (in z order). */
	const int slabs = s.slabs;
	s.model.assign(slabs, std::array<double, 7>{});
	s.fitted.assign(slabs, 0);
	slabHarmonics.assign(slabs, {0.0f, 0.0f, 0.0f, 0.0f});
	slabRadius.assign(slabs, 0.0f);
	cv::parallel_for_(cv::Range(0, slabs), [&](const cv::Range &range) {
		for (int sl = range.start; sl < range.end; sl++) {
			if (s.slabCount[sl] < 40)
				continue;
			std::vector<std::array<double, kSlabTerms>> X;
			std::vector<double> y, res;
			sampleSlab(s, sl, X, y);
			dropOutlyingSamples(X, y, s.gap);
			double sigma = 0.0;
			const Eigen::Matrix<double, kSlabTerms, 1> coef = robustLinearFit<kSlabTerms>(X, y, 0.01 * s.gap, res, sigma);
			slabRadius[sl] = static_cast<float>(coef(0));
			slabHarmonics[sl] = {static_cast<float>(coef(2)), static_cast<float>(coef(3)), static_cast<float>(coef(4)),
					     static_cast<float>(coef(5))};
			s.model[sl] = {coef(0), coef(1), coef(2), coef(3), coef(4), coef(5), sigma};
			s.fitted[sl] = 1;
		}
	});
}

std::vector<std::vector<uint32_t>> Unfolder::Impl::pointsBeyondCut(const AppendageSlabs &s) const
{
	/* The points farther out than the cut, in one pass in order (a handle is a few of them). */
	const int slabs = s.slabs;
	const double step = s.step, gap = s.gap;
	std::vector<double> slabCut(slabs, 0.0);
	for (int sl = 0; sl < slabs; sl++)
		slabCut[sl] = std::max({2.0 * gap, 0.04 * s.model[sl][0], 5.0 * s.model[sl][6]});
	/* The model's least value over its slab: |cos|, |sin|, |cos 2a|, |sin 2a| <= 1 and the
	 * height within half a step of the slab's middle (a whole step and a micrometre taken for
	 * the rounding); a point no farther out than that by the cut is not out, without its
	 * angle's divisions (on a round wall nearly all of them). */
	std::vector<float> slabSure(slabs, -HUGE_VALF);
	for (int sl = 0; sl < slabs; sl++) {
		const auto &mo = s.model[sl];
		const double waves = std::abs(mo[2]) + std::abs(mo[3]) + std::abs(mo[4]) + std::abs(mo[5]);
		const double least = mo[0] - std::abs(mo[1]) * step - waves * (1.0 + 1e-6) - 1e-3 - 1e-9 * std::abs(mo[0]);
		if (s.fitted[sl] && std::isfinite(least))
			slabSure[sl] = static_cast<float>(std::nextafter(least + slabCut[sl], -HUGE_VAL));
	}
	const size_t n = cyl.size();
	const std::vector<uint8_t> &slabOf = scratchSlab;
	std::vector<std::vector<uint32_t>> chunkOut(chunkCount(n, kPointChunk));
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		for (size_t i = begin; i < end; i++) {
			const uint8_t sl = slabOf[i];
			if (sl == kNoSlab || !s.fitted[sl])
				continue;
			if (cyl.r[i] < slabSure[sl])
				continue;
			const auto &mo = s.model[sl];
			double x[kSlabTerms];
			slabDesignRow(cyl, static_cast<uint32_t>(i), cyl.zMin + sl * step + 0.5 * step, x);
			double model = 0.0;
			for (int t = 0; t < kSlabTerms; t++)
				model += x[t] * mo[t];
			if (cyl.r[i] - model > slabCut[sl])
				chunkOut[ch].push_back(static_cast<uint32_t>(i));
		}
	});
	return chunkOut;
}

void Unfolder::Impl::growAppendages(AppendageSlabs &s, std::vector<uint8_t> &flags) const
{
	/* Where an appendage joins the wall it is closer to it than the cut: within 3 slabs and one
	 * angular bin of the points found, points more than max(half a wall gap, 3 sigmas, 1 % of the
	 * radius) outside are the appendage too (decoration stays: it is within half a wall gap). */
	const int slabs = s.slabs;
	const double step = s.step, gap = s.gap;
	cv::parallel_for_(cv::Range(0, slabs), [&](const cv::Range &range) {
		for (int sl = range.start; sl < range.end; sl++) {
			std::array<uint8_t, 36> near{};
			for (int q = std::max(0, sl - 3); q <= std::min(slabs - 1, sl + 3); q++)
				for (int b = 0; b < 36; b++)
					if (s.bins[q][b])
						near[b] = near[(b + 1) % 36] = near[(b + 35) % 36] = 1;
			if (std::count(near.begin(), near.end(), 1) == 0 || s.model[sl][0] <= 0.0)
				continue;
			const auto &mo = s.model[sl];
			const double lo = cyl.zMin + sl * step, hi = lo + step, zc = lo + 0.5 * step;
			const double cut = std::max({0.5 * gap, 3.0 * mo[6], 0.01 * mo[0]});
			const auto [b, e] = zRange(lo, hi);
			size_t found = 0;
			for (size_t k = b; k < e; k++) {
				const uint32_t i = zOrder[k];
				if (flags[i] || !(cyl.z[i] >= lo && (cyl.z[i] < hi || sl == slabs - 1)) || !(cyl.r[i] > 0.0f))
					continue;
				if (!near[std::clamp(static_cast<int>((cyl.theta[i] + M_PI) / kTwoPi * 36.0), 0, 35)])
					continue;
				const double c = cyl.x[i] / cyl.r[i], sn = cyl.y[i] / cyl.r[i];
				const double model = mo[0] + mo[1] * (cyl.z[i] - zc) + mo[2] * c + mo[3] * sn + mo[4] * (2 * c * c - 1) +
						     mo[5] * (2 * sn * c);
				if (cyl.r[i] - model > cut) {
					flags[i] = 1;
					found++;
				}
			}
			s.counts[sl] += found;
		}
	});
}

void Unfolder::Impl::keepDecoration(AppendageSlabs &s, std::vector<uint8_t> &flags,
				    const std::vector<std::vector<uint32_t>> &found) const
{
	/* The points found beyond the cut, in cells of one slab by about a slab's width of arc,
	 * joined into pieces (cells that touch, the angle wrapping). A piece is an appendage (a loop
	 * handle, a spout) when at least two of its cells hold the wall and, a clear gap (3 mm, 2
	 * wall gaps) farther out, the piece: it stands off the wall with the wall seen under it, as
	 * a loop does. Otherwise, when it rises from the wall (its points come within 2 wall gaps of
	 * the cut), it is decoration (a boss, a lug, a short cordon): left in the wall, its relief
	 * measured like any other. */
	const int slabs = s.slabs;
	const double step = s.step, gap = s.gap;
	double rMax = 0.0;
	for (int sl = 0; sl < slabs; sl++)
		if (s.fitted[sl])
			rMax = std::max(rMax, s.model[sl][0]);
	const int bins = std::clamp(static_cast<int>(std::lround(kTwoPi * rMax / step)), 36, 720);
	auto binOf = [&](uint32_t i) {
		return std::clamp(static_cast<int>((cyl.theta[i] + M_PI) / kTwoPi * bins), 0, bins - 1);
	};
	const std::vector<uint8_t> &slabOf = scratchSlab;
	/* The cells with points found, as indices sl * bins + b. */
	std::vector<int32_t> cellPiece(static_cast<size_t>(slabs) * bins, -1);
	std::vector<uint8_t> slabFound(static_cast<size_t>(std::max(slabs, 0)), 0);
	size_t candidates = 0;
	for (const auto &out : found)
		for (uint32_t i : out)
			if (flags[i] == 1) {
				cellPiece[static_cast<size_t>(slabOf[i]) * bins + binOf(i)] = 0;
				slabFound[slabOf[i]] = 1;
				candidates++;
			}
	if (candidates == 0)
		return;
	/* The pieces: a flood fill over the cells found (8 neighbours, the angle wrapping). */
	std::vector<int> pieceLoops;
	std::vector<size_t> stack;
	for (size_t c = 0; c < cellPiece.size(); c++) {
		if (cellPiece[c] != 0)
			continue;
		const int id = static_cast<int>(pieceLoops.size()) + 1;
		pieceLoops.push_back(0);
		cellPiece[c] = id;
		stack.assign(1, c);
		while (!stack.empty()) {
			const size_t at = stack.back();
			stack.pop_back();
			const int sl = static_cast<int>(at / bins), b = static_cast<int>(at % bins);
			for (int dsl = -1; dsl <= 1; dsl++)
				for (int db = -1; db <= 1; db++) {
					const int q = sl + dsl;
					if (q < 0 || q >= slabs)
						continue;
					const size_t nb = static_cast<size_t>(q) * bins + (b + db + bins) % bins;
					if (cellPiece[nb] == 0) {
						cellPiece[nb] = id;
						stack.push_back(nb);
					}
				}
		}
	}
	/* Per cell of a piece: every point's distance out of its slab's model, sorted, and its
	 * quarter of the cell (two halves of its arc by two of its height). A loop cell holds the
	 * wall (within max(half a wall gap, 3 sigmas)) and, past a gap, the piece, both in each of
	 * its four quarters: the piece stands over the wall. A piece that ends abruptly beside the
	 * wall (an applied cordon's end) has the two side by side, never in all four quarters. */
	const double loopGap = std::max(3.0, 2.0 * gap);
	/* Per piece, how near its points beyond the cut come to the cut: a piece that rises from the
	 * wall crosses it; one that floats clear of it (a stray point, a detached fragment) does not
	 * and is no decoration. */
	std::vector<float> pieceLeast(pieceLoops.size(), HUGE_VALF);
	std::vector<std::vector<std::pair<float, uint8_t>>> cellOut;
	for (int sl = 0; sl < slabs; sl++) {
		if (!slabFound[sl] || !s.fitted[sl])
			continue;
		const auto &mo = s.model[sl];
		const double lo = cyl.zMin + sl * step, zc = lo + 0.5 * step;
		const double wall = std::max(0.5 * gap, 3.0 * mo[6]), cut = std::max({2.0 * gap, 0.04 * mo[0], 5.0 * mo[6]});
		cellOut.assign(bins, {});
		const auto [b, e] = zRange(lo, lo + step);
		for (size_t k = b; k < e; k++) {
			const uint32_t i = zOrder[k];
			if (slabOf[i] != sl)
				continue;
			const double f = (cyl.theta[i] + M_PI) / kTwoPi * bins;
			const int bin = std::clamp(static_cast<int>(f), 0, bins - 1);
			if (cellPiece[static_cast<size_t>(sl) * bins + bin] <= 0)
				continue;
			double x[kSlabTerms];
			slabDesignRow(cyl, i, zc, x);
			double model = 0.0;
			for (int t = 0; t < kSlabTerms; t++)
				model += x[t] * mo[t];
			const uint8_t quarter = static_cast<uint8_t>((f - bin >= 0.5 ? 1 : 0) | (cyl.z[i] >= zc ? 2 : 0));
			const double out = cyl.r[i] - model;
			cellOut[bin].emplace_back(static_cast<float>(out), quarter);
			if (out > cut) {
				float &least = pieceLeast[cellPiece[static_cast<size_t>(sl) * bins + bin] - 1];
				least = std::min(least, static_cast<float>(out - cut));
			}
		}
		for (int bin = 0; bin < bins; bin++) {
			auto &v = cellOut[bin];
			if (v.size() < 8)
				continue;
			std::sort(v.begin(), v.end());
			size_t far = v.size();
			for (size_t q = 1; q < v.size(); q++)
				if (v[q].first - v[q - 1].first >= loopGap && v[q].first > cut) {
					far = q;
					break;
				}
			if (far == v.size())
				continue;
			unsigned wallQuarters = 0, farQuarters = 0;
			for (size_t q = 0; q < v.size(); q++) {
				if (q >= far)
					farQuarters |= 1u << v[q].second;
				else if (std::abs(v[q].first) <= wall)
					wallQuarters |= 1u << v[q].second;
			}
			if ((wallQuarters & farQuarters) == 0xFu)
				pieceLoops[cellPiece[static_cast<size_t>(sl) * bins + bin] - 1]++;
		}
	}
	/* The decoration's points back in the wall; the appendages' counts and bins anew. */
	std::fill(s.counts.begin(), s.counts.end(), 0);
	for (auto &bb : s.bins)
		bb.fill(0);
	for (const auto &out : found)
		for (uint32_t i : out) {
			if (flags[i] != 1)
				continue;
			const int piece = cellPiece[static_cast<size_t>(slabOf[i]) * bins + binOf(i)];
			if (piece > 0 && pieceLoops[piece - 1] < 2 && pieceLeast[piece - 1] <= 2.0 * gap) {
				flags[i] = 0;
				continue;
			}
			s.counts[slabOf[i]]++;
			s.bins[slabOf[i]][std::clamp(static_cast<int>((cyl.theta[i] + M_PI) / kTwoPi * 36.0), 0, 35)] = 1;
		}
}

void Unfolder::Impl::findAppendages()
{
	/* Per slab of height, the section as the axis estimation models it (radius + first and
	 * second harmonics + a slope, Huber-fitted: a handle is a minority of a slab's points); the
	 * points farther out than max(2 wall gaps, 4 % of the radius, 5 robust sigmas) are an
	 * appendage when they cover less than 40 % of the circle (all around, it is a rim or a
	 * flange, part of the relic of revolution). */
	const size_t n = cyl.size();
	cyl.appendage.clear();
	ends.clear();
	bottomBaseTop = -HUGE_VAL;
	slabHarmonics.clear();
	slabRadius.clear();
	const double height = cyl.zMax - cyl.zMin;
	if (!(height > 0.0) || n < 200)
		return;
	AppendageSlabs s;
	s.gap = std::max(1.5, 4.0 * cyl.spacingMm);
	s.slabs = std::clamp(static_cast<int>(height / std::max(2.0, 3.0 * cyl.spacingMm)), 8, 240);
	s.step = height / s.slabs;
	const int slabs = s.slabs;
	std::vector<uint8_t> flags(n, 0);
	findInteriorEndsStage(flags);
	s.counts.assign(slabs, 0);
	s.bins.assign(slabs, {});
	slabZ0 = cyl.zMin;
	slabStep = s.step;
	bottomBaseTop = findBottomBaseTop();
	assignSlabs(s, flags);
	fitSlabModels(s);
	const std::vector<std::vector<uint32_t>> chunkOut = pointsBeyondCut(s);
	const std::vector<uint8_t> &slabOf = scratchSlab;
	for (const auto &out : chunkOut)
		for (uint32_t i : out) {
			flags[i] = 1;
			s.counts[slabOf[i]]++;
			s.bins[slabOf[i]][std::clamp(static_cast<int>((cyl.theta[i] + M_PI) / kTwoPi * 36.0), 0, 35)] = 1;
		}
	/* All around, it is a rim or a flange. */
	std::vector<uint8_t> rim(slabs, 0);
	for (int sl = 0; sl < slabs; sl++)
		if (std::count(s.bins[sl].begin(), s.bins[sl].end(), 1) > 14) {
			rim[sl] = 1;
			s.counts[sl] = 0;
			s.bins[sl].fill(0);
		}
	for (const auto &out : chunkOut)
		for (uint32_t i : out)
			if (rim[slabOf[i]])
				flags[i] = 0;
	keepDecoration(s, flags, chunkOut);
	growAppendages(s, flags);
	const size_t appendagePoints = std::accumulate(s.counts.begin(), s.counts.end(), size_t(0));
	if (appendagePoints > 0 || !ends.empty())
		cyl.appendage = std::move(flags);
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

/* The corner between a flat base and the wall, from the points near the meridian: the base's
 * line (z = a + b r, fitted to the points under the spline's base stretch base0..base1) meets the
 * wall's curve (its offset from the line through the rough corner along wallDir, quadratic in
 * the distance along it, plus a term in the angle from the meridian for oval sections), fitted to
 * the points 1.5 to 10 mm up the wall. The spline (5 mm knots) rounds the corner; the points do
 * not: on the squat bowl of the tests the spline's lines put the corner 0.5 mm up the wall, which
 * the whole development's y carried. false when either fit has too few points or they do not
 * meet near the rough corner. */
bool Unfolder::Impl::refineBaseCorner(double angleRad, const Eigen::Vector2d &base0, const Eigen::Vector2d &base1,
				      const Eigen::Vector2d &corner, const Eigen::Vector2d &wallDir, BaseCorner &out) const
{
	const size_t n = cyl.size();
	if (zOrder.size() != n || n == 0)
		return false;
	const bool haveInward = cyl.inward.size() == n, haveAppendage = cyl.appendage.size() == n;
	const double sector = 20.0 * M_PI / 180.0, gate = std::max(1.0, 4.0 * cyl.spacingMm);
	const Eigen::Vector2d w = wallDir.normalized(), nrm(-w.y(), w.x());
	const Eigen::Vector2d db = base1 - base0;
	const double baseLen = db.norm();
	if (!(baseLen > 1.0))
		return false;
	const Eigen::Vector2d ub = db / baseLen;
	const double rLo = base0.x() + 0.3 * (corner.x() - base0.x()), rHi = corner.x() - 2.5;
	const double tLo = 1.5, tHi = 10.0;
	const double zLo = std::min(corner.y(), corner.y() + tHi * w.y()) - 2.0 * gate;
	const double zHi = std::max(corner.y(), corner.y() + tHi * w.y()) + 2.0 * gate;
	std::vector<Eigen::Vector2d> basePts;	 // (r, z)
	std::vector<Eigen::Vector3d> wallPts; // (t, h, angle from the meridian)
	const auto [b, e] = zRange(zLo, zHi);
	/* At most about 20,000 of the base's points (an even stride over the band's). */
	const size_t baseStride = std::max<size_t>(1, (e - b) / 20000);
	size_t seen = 0;
	for (size_t at = b; at < e; at++) {
		const uint32_t i = zOrder[at];
		if ((haveInward && cyl.inward[i]) || (haveAppendage && cyl.appendage[i]))
			continue;
		const double da = std::remainder(static_cast<double>(cyl.theta[i]) - angleRad, 2.0 * M_PI);
		const Eigen::Vector2d q(cyl.r[i], cyl.z[i]);
		/* The base all around (a plane across the axis: a mark on it, on the meridian, weighs
		 * little), the wall near the meridian (it may be oval). */
		if (q.x() >= rLo && q.x() <= rHi && (seen++ % baseStride) == 0) {
			const Eigen::Vector2d rel = q - base0;
			const double off = rel.x() * ub.y() - rel.y() * ub.x();
			if (std::abs(off) < gate)
				basePts.push_back(q);
		}
		if (std::abs(da) > sector)
			continue;
		const Eigen::Vector2d rel = q - corner;
		const double t = rel.dot(w), h = rel.dot(nrm);
		if (t >= tLo && t <= tHi && std::abs(h) < gate + 0.02 * t * t)
			wallPts.emplace_back(t, h, da);
	}
	if (basePts.size() < 30 || wallPts.size() < 30)
		return false;
	/* Least squares with two trims at 3 sigma (rounding, stray points). */
	Eigen::Vector2d baseFit;
	Eigen::Vector4d wallFit;
	std::vector<uint8_t> useB(basePts.size(), 1), useW(wallPts.size(), 1);
	for (int pass = 0; pass < 3; pass++) {
		Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
		Eigen::Vector2d y = Eigen::Vector2d::Zero();
		for (size_t k = 0; k < basePts.size(); k++)
			if (useB[k]) {
				const Eigen::Vector2d row(1.0, basePts[k].x());
				A += row * row.transpose();
				y += row * basePts[k].y();
			}
		baseFit = A.ldlt().solve(y);
		Eigen::Matrix4d B = Eigen::Matrix4d::Zero();
		Eigen::Vector4d c = Eigen::Vector4d::Zero();
		for (size_t k = 0; k < wallPts.size(); k++)
			if (useW[k]) {
				const double t = wallPts[k].x();
				const Eigen::Vector4d row(1.0, t, t * t, wallPts[k].z());
				B += row * row.transpose();
				c += row * wallPts[k].y();
			}
		wallFit = B.ldlt().solve(c);
		if (!baseFit.allFinite() || !wallFit.allFinite())
			return false;
		if (pass == 2)
			break;
		double sb = 0, sw = 0;
		size_t nb = 0, nw = 0;
		for (size_t k = 0; k < basePts.size(); k++)
			if (useB[k]) {
				sb += std::pow(basePts[k].y() - baseFit(0) - baseFit(1) * basePts[k].x(), 2);
				nb++;
			}
		for (size_t k = 0; k < wallPts.size(); k++)
			if (useW[k]) {
				const double t = wallPts[k].x();
				sw += std::pow(wallPts[k].y() - wallFit(0) - wallFit(1) * t - wallFit(2) * t * t - wallFit(3) * wallPts[k].z(), 2);
				nw++;
			}
		const double cb = 9.0 * sb / std::max<size_t>(nb, 1) + 1e-8, cw = 9.0 * sw / std::max<size_t>(nw, 1) + 1e-8;
		for (size_t k = 0; k < basePts.size(); k++)
			useB[k] = std::pow(basePts[k].y() - baseFit(0) - baseFit(1) * basePts[k].x(), 2) <= cb;
		for (size_t k = 0; k < wallPts.size(); k++) {
			const double t = wallPts[k].x();
			useW[k] = std::pow(wallPts[k].y() - wallFit(0) - wallFit(1) * t - wallFit(2) * t * t - wallFit(3) * wallPts[k].z(), 2) <= cw;
		}
	}
	/* The wall's curve at the meridian, p(t) = corner + t w + h(t) n, meets the base's line where
	 * g(t) = z(t) - a - b r(t) = 0: Newton from t = 0. */
	auto at = [&](double t) { return Eigen::Vector2d(corner + t * w + (wallFit(0) + wallFit(1) * t + wallFit(2) * t * t) * nrm); };
	double t = 0.0;
	for (int it = 0; it < 20; it++) {
		const Eigen::Vector2d p = at(t), dp = w + (wallFit(1) + 2.0 * wallFit(2) * t) * nrm;
		const double g = p.y() - baseFit(0) - baseFit(1) * p.x(), dg = dp.y() - baseFit(1) * dp.x();
		if (!(std::abs(dg) > 1e-9))
			return false;
		const double step = g / dg;
		t -= step;
		if (std::abs(step) < 1e-7)
			break;
	}
	if (!(std::abs(t) < 5.0))
		return false;
	out.point = at(t);
	out.wallDir = (w + (wallFit(1) + 2.0 * wallFit(2) * t) * nrm).normalized();
	out.baseDir = -Eigen::Vector2d(1.0, baseFit(1)).normalized();
	out.baseA = baseFit(0);
	out.baseB = baseFit(1);
	out.origin = corner;
	out.w = w;
	out.n = nrm;
	out.h0 = wallFit(0);
	out.h1 = wallFit(1);
	out.h2 = wallFit(2);
	out.tCorner = t;
	return out.point.allFinite() && out.wallDir.allFinite();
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
	const bool haveAppendage = cyl.appendage.size() == cyl.size();
	auto add = [&](uint32_t i) {
		if ((haveInward && cyl.inward[i]) || (haveAppendage && cyl.appendage[i]))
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

/* The stages of Unfolder::run, in order. Each reads the plan's fields that the stages before it
 * wrote and writes its own (plan.h). */

std::future<void> Unfolder::Impl::startSmoothProfile(const UnfoldPlan &plan)
{
	/* The relief's smooth profile (with the straight axis) depends on the axis alone: fitted on
	 * a thread of its own beside the meridian and the sections (it is mostly one core's work),
	 * waited for at the relief's stage (or on any return before it: the future's destructor).
	 * Not when the unfolding is held to one thread (cv::setNumThreads, --threads 1). */
	std::future<void> job;
	const bool wanted = plan.axisGuide || plan.guide == GuideMode::Meridian;
	if (wanted && !haveProfile && cv::getNumThreads() > 1) {
		try {
			job = std::async(std::launch::async, [this] { prepareSmoothProfile(); });
		} catch (const std::system_error &) {
			prepareSmoothProfile(); // no thread to be had
		}
	}
	return job;
}

Status Unfolder::Impl::planMeridian(UnfoldPlan &plan, double epsMm)
{
	/* Prime meridian (paper 3.2) and its B-spline (3.3). */
	MeridianOptions mo;
	mo.angleRad = plan.angleRad;
	mo.halfWidthMm = epsMm;
	mo.binsOverBand = fragment;
	plan.meridian = extractPrimeMeridian(cyl, mo);
	if (!plan.meridian.status.ok())
		return plan.meridian.status;
	plan.profile = sampleMeridian(plan.meridian.curve, plan.angleRad);
	return {};
}

Status Unfolder::Impl::planBase(UnfoldPlan &plan, SplitMode askedSplit)
{
	if (plan.guide == GuideMode::Centerline) {
		Status s = prepareCenterline();
		if (!s.ok())
			return s;
	}
	/* The base and its corner (base_profile.h), with the axis only. */
	if (plan.axisGuide) {
		BaseProfileOptions bpo;
		bpo.angleRad = plan.angleRad;
		bpo.spacingMm = cyl.spacingMm;
		const double rho = plan.angleRad;
		plan.base = findBaseProfile(std::move(plan.profile), bpo,
					    [&](const Eigen::Vector2d &b0, const Eigen::Vector2d &b1,
						const Eigen::Vector2d &corner, const Eigen::Vector2d &wallDir,
						BaseCorner &out) {
						    return refineBaseCorner(rho, b0, b1, corner, wallDir, out);
					    });
		plan.profile = std::move(plan.base.profile);
	}
	const MeridianPolyline &mline = plan.profile;
	const size_t kBase = plan.base.kBase;
	const bool haveCorner = plan.base.haveCorner;
	/* The split: Auto takes the meridian's where the wall runs flat (sections.h). */
	plan.split = askedSplit != SplitMode::Auto			? askedSplit
		     : plan.axisGuide && chooseSplit(mline, kBase) ? SplitMode::Meridian
								    : SplitMode::Guide;
	/* The base: the profile's first stretch when it starts near the axis and runs within 20
	 * degrees of flat (it faces along the axis): it is drawn as its own image, and the wall's
	 * rows start where the wall does (dense samples from kBase on). Split along the meridian,
	 * the base is developed: its rows run from the axis to the corner, the wall's from there. */
	plan.separateBase = plan.split == SplitMode::Guide;
	/* Split along the meridian with a base: nBase rows across it (the corner on row nBase, so
	 * that no patch cuts the corner, whose chord would shorten every row above it), the rest up
	 * the wall, each part in equal arcs. */
	const int rows = plan.rows;
	plan.nBase = plan.split == SplitMode::Meridian && haveCorner && plan.guide != GuideMode::Meridian
			     ? std::clamp(static_cast<int>(std::lround(rows * mline.arc[kBase] / mline.arc.back())), 1,
					  rows - 1)
			     : 0;
	/* Row nBase lies on the base's corner (a base drawn apart, or one developed across). */
	plan.cornerRow = plan.nBase;
	plan.rowOnCorner = haveCorner && (plan.separateBase || plan.nBase > 0);
	plan.wallStartArc = plan.separateBase || plan.nBase > 0 ? mline.arc[kBase] : 0.0;
	plan.baseRowZ = baseRowHeights(plan);
	return {};
}

std::vector<double> Unfolder::Impl::baseRowHeights(const UnfoldPlan &plan) const
{
	/* The base's rows at radii r_i = r_corner i / nBase from the axis, each at the median height
	 * of the points around it all around the axis (within a row's width of r_i and 2 mm of the
	 * profile): the meridian's spline follows a mark on the base, which its ring does not. */
	const int nBase = plan.nBase;
	std::vector<double> baseRowZ(nBase, 0.0);
	if (nBase <= 0)
		return baseRowZ;
	const double width = plan.base.cornerRZ.x() / nBase, half = std::max(0.5 * width, 2.0 * cyl.spacingMm),
		     gate = 2.0;
	std::vector<std::vector<float>> ring(nBase);
	double zMinB = 1e300, zMaxB = -1e300;
	for (int i = 0; i < nBase; i++) {
		baseRowZ[i] = atArc(plan.profile, plan.wallStartArc * i / nBase).z();
		zMinB = std::min(zMinB, baseRowZ[i]);
		zMaxB = std::max(zMaxB, baseRowZ[i]);
	}
	const size_t n = cyl.size();
	const bool haveInward = cyl.inward.size() == n, haveAppendage = cyl.appendage.size() == n;
	const auto [b, e] = zRange(zMinB - gate, zMaxB + gate);
	for (size_t at = b; at < e; at++) {
		const uint32_t k = zOrder[at];
		if ((haveInward && cyl.inward[k]) || (haveAppendage && cyl.appendage[k]))
			continue;
		const double r = cyl.r[k];
		const int i = static_cast<int>(std::lround(r / width));
		if (i < 0 || i >= nBase || std::abs(r - i * width) > half || std::abs(cyl.z[k] - baseRowZ[i]) > gate)
			continue;
		ring[i].push_back(cyl.z[k]);
	}
	for (int i = 0; i < nBase; i++)
		if (ring[i].size() >= 10) {
			auto mid = ring[i].begin() + ring[i].size() / 2;
			std::nth_element(ring[i].begin(), mid, ring[i].end());
			baseRowZ[i] = *mid;
		}
	return baseRowZ;
}

double Unfolder::Impl::smoothRadiusAt(double z) const
{
	const double last = static_cast<double>(profileR.size() - 1);
	const double u = std::clamp((z - profileZ0) * profileInvStep, 0.0, last);
	const size_t q = std::min(profileR.size() - 2, static_cast<size_t>(u));
	const double fu = u - q;
	return profileR[q] + fu * (profileR[q + 1] - profileR[q]);
}

void Unfolder::Impl::planControlGrid(UnfoldPlan &plan, int fourierOrder, std::future<void> &profileJob)
{
	/* Control points: P_i0 on the meridian, P_ij from a robust smooth fit of the section. */
	const int rows = plan.rows;
	const Sections &sec = plan.placed.sections;
	const bool axisGuide = plan.axisGuide;
	double rowSpacing = 0.0;
	for (int i = 0; i < rows; i++)
		rowSpacing += (sec.origin[i + 1] - sec.origin[i]).norm();
	rowSpacing /= rows;
	/* The slab: half a row, from the cloud's height (not the meridian's, which the dial moves). */
	if (axisGuide)
		rowSpacing = (cyl.zMax - cyl.zMin) / rows;
	const double halfWidth = std::clamp(0.5 * rowSpacing, 2.0 * cyl.spacingMm, 10.0);
	SectionFitOptions &fo = plan.fits;
	fo.fourierOrder = fourierOrder;
	fo.wallGapMm = std::max(1.5, 4.0 * cyl.spacingMm);
	/* With the straight axis the fits are made on a fixed grid of heights (a quarter of the slab
	 * apart) and evaluated at the section's offset from its grid height: the dial changes the
	 * sections' heights a little and reuses the fits. */
	const double gridStep = 0.25 * halfWidth;
	ControlGridOptions go;
	go.rows = rows;
	go.cols = plan.cols;
	go.fourierOrder = fo.fourierOrder;
	go.axisGuide = axisGuide;
	go.meridianFromFit = axisGuide && plan.split == SplitMode::Guide;
	go.keepRow = plan.base.haveCorner ? 0 : -1;
	go.nBase = plan.nBase;
	go.flatRows = plan.flatRows;
	ControlGridInput gi;
	gi.sections = &sec;
	gi.meridianPoints = plan.placed.meridianPoints;
	gi.meridian = plan.profile.p;
	const int cornerRow = plan.cornerRow;
	const bool rowOnCorner = plan.rowOnCorner;
	/* A fragment's rows take their radius from the smooth profile r0(z) (prepareSmoothProfile,
	 * waited for here), their shape around it from the sections' fits: a slab of half a row
	 * (1.25 mm on a 50 mm sherd of 20 rows) follows an incised line or a cordon across it (its
	 * radius 0.55 mm into a line 0.5 mm deep), and the grid carried the decoration into the
	 * development: each row's length scaled by its radius, the meridian's arc lengthened over
	 * every groove (0.14 mm RMS on the necked jar's incised shoulder, 0.07 on the profile). The
	 * relief is measured from the same r0 (ProjectionOptions::useProfile). */
	plan.gridOnProfile = false;
	if (fragment && axisGuide && !plan.flatRows && plan.nBase == 0) {
		if (profileJob.valid())
			profileJob.get();
		else if (!haveProfile)
			prepareSmoothProfile();
		plan.gridOnProfile = profileR.size() > 2;
	}
	const bool onProfile = plan.gridOnProfile;
	gi.fitSection = [&, onProfile](int i, double &offset) {
		Eigen::Vector3d fitOrigin = sec.origin[i];
		double fitOffset = 0.0;
		if (axisGuide) {
			double k = std::round((sec.origin[i].z() - cyl.zMin) / gridStep);
			/* The first row on a base's corner: a slab about it holds the base's edge inside
			 * the wall, which pulls the fit in; the slab just above it, whose fit (quadratic
			 * in the height) reaches down to the corner, holds only the wall. */
			if (i == cornerRow && rowOnCorner)
				k = std::ceil((sec.origin[i].z() + halfWidth - cyl.zMin) / gridStep);
			fitOrigin = Eigen::Vector3d(0, 0, cyl.zMin + k * gridStep);
			fitOffset = sec.origin[i].z() - fitOrigin.z();
		}
		offset = fitOffset;
		SectionFitResult fit = sectionFit(fitOrigin, sec.tangent[i], sec.e1[i], sec.e2[i], halfWidth, axisGuide, fo);
		if (onProfile && fit.ok && !(i == cornerRow && rowOnCorner)) {
			/* The fit moved to r0(z_i) at the section's offset, its mean over the bins it
			 * covers (the profile's level over the arc), its shape kept; the circle of the
			 * angles it does not cover on r0. */
			double sum = 0.0;
			int bins = 0;
			const int nb = static_cast<int>(fit.covered.size());
			for (int b = 0; b < nb; b++)
				if (fit.covered[b]) {
					sum += fit.radiusAt((b + 0.5) * kTwoPi / nb, fitOffset);
					bins++;
				}
			const double r0 = smoothRadiusAt(sec.origin[i].z());
			if (bins > 0)
				fit.coefficients(0) += r0 - sum / bins;
			fit.circleRadius = r0 - fit.circleSlope * fitOffset;
		}
		return fit;
	};
	plan.grid = buildControlGrid(gi, go);
}

void Unfolder::Impl::planRelief(UnfoldPlan &plan, std::future<void> &profileJob)
{
	/* With the straight axis the sections' frame (e1, e2) is the aligned x, y, so a point's
	 * angle in it is the one cached with the axis (the paper's method; the analytic peers
	 * take the angle itself from atan2 all the same). */
	const Sections &sec = plan.placed.sections;
	plan.thetaIsAngle = plan.axisGuide && plan.method == Method::Paper &&
			    sectionIsAligned(sec.origin[0], sec.tangent[0], sec.e1[0], sec.e2[0]);
	if (profileJob.valid())
		profileJob.get();
	else if (plan.axisGuide && !plan.profileRows && !haveProfile)
		prepareSmoothProfile();
	plan.useProfile = plan.axisGuide && !plan.profileRows && profileR.size() > 2 && plan.thetaIsAngle;
	/* The meridian guide's tilted sections stand on origins on the axis spaced unlike its rows
	 * (a frame that jumps about 1.5 mm a row): its relief is measured from the smooth profile
	 * about the same straight axis, along the profile's normal (the section's shape, an oval's,
	 * is not taken out there). */
	if (plan.guide == GuideMode::Meridian) {
		if (!haveProfile)
			prepareSmoothProfile();
		plan.reliefFromProfile = profileR.size() > 2;
	}
}

ProjectionResult Unfolder::Impl::projectStage(const UnfoldPlan &plan)
{
	/* Project every point to its patch (3.4) and develop it. */
	ProjectionOptions po;
	po.method = plan.method;
	po.axisGuide = plan.axisGuide;
	po.profileRows = plan.profileRows;
	po.thetaIsAngle = plan.thetaIsAngle;
	po.useProfile = plan.useProfile;
	po.reliefFromProfile = plan.reliefFromProfile;
	ProjectionGrid pg;
	pg.rows = plan.rows;
	pg.cols = plan.cols;
	pg.sections = &plan.placed.sections;
	pg.patches = plan.patches;
	pg.developed = &plan.developed;
	pg.peers = &plan.peers;
	pg.reliefTable = plan.grid.reliefTable;
	pg.rowPos = plan.grid.rowPos;
	pg.lookup = &plan.lookup;
	pg.rowArc = plan.rowArc;
	pg.profileOff = profileOff;
	pg.profileInvNorm = profileInvNorm;
	return projectPoints(cyl, pg, po, std::move(scratchBeyond));
}

Parts Unfolder::Impl::partsStage(const UnfoldPlan &plan, std::span<float> relief) const
{
	/* What each point is (parts.h): appendages, the ends inside the wall and the base are left
	 * out of the development. */
	PartsOptions pao;
	pao.angleRad = plan.angleRad;
	pao.spacingMm = cyl.spacingMm;
	pao.baseOnProfile = plan.base.kBase > 0 && plan.separateBase;
	if (pao.baseOnProfile) {
		pao.lookup = &plan.lookup;
		pao.zTop = plan.profile.p[plan.base.kBase].z() + 2.0 * plan.fits.wallGapMm;
		pao.wallStartArc = plan.wallStartArc;
		pao.haveCorner = plan.base.haveCorner;
		pao.cornerRZ = plan.base.cornerRZ;
		pao.cornerWallDir = plan.base.cornerWallDir;
		pao.cornerBaseDir = plan.base.cornerBaseDir;
	}
	return assignParts(cyl, ends, relief, pao);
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
	result.status = m.prepareAxis(options.axis, options.flip, result.timingsMs);
	if (!result.status.ok())
		return result;
	result.axis = m.axis;
	result.orientation = m.orientation;
	result.meanRadiusMm = m.meanRadius;
	result.pointSpacingMm = m.cyl.spacingMm;
	result.rows = options.rows;
	result.cols = options.cols;
	UnfoldPlan plan;
	startPlan(plan, options);
	/* A fragment's prime meridian runs through its middle; the dial turns it from there. */
	if (m.fragment) {
		plan.angleRad += m.fragmentMiddleRad;
		result.fragmentMiddleDeg = m.fragmentMiddleRad * 180.0 / M_PI;
		result.meridianDeg = plan.angleRad * 180.0 / M_PI;
	}
	std::future<void> profileJob = m.startSmoothProfile(plan);

	stage("meridian");
	auto t0 = Clock::now();
	result.status = m.planMeridian(plan, options.epsMm);
	if (!result.status.ok())
		return result;
	result.epsMm = plan.meridian.halfWidthMm;
	result.meridianPoints = plan.meridian.bandPoints;
	result.timingsMs["meridian"] = msSince(t0);

	stage("sections");
	t0 = Clock::now();
	result.status = m.planBase(plan, options.split);
	if (!result.status.ok())
		return result;
	result.split = plan.split;
	planSections(plan, m.guide);
	m.planControlGrid(plan, options.fourierOrder, profileJob);
	result.wallGapMm = plan.fits.wallGapMm;
	result.controlPointsAligned = plan.grid.P;
	result.timingsMs["sections"] = msSince(t0);
	planDevelopment(plan);
	result.seamColumn = plan.developed.seam;
	result.developedControlPoints = plan.developed.right;
	result.developedControlPointsLeft = plan.developed.left;

	stage("projection");
	t0 = Clock::now();
	planRows(plan);
	m.planRelief(plan, profileJob);
	ProjectionResult projected = m.projectStage(plan);
	result.x = std::move(projected.x);
	result.y = std::move(projected.y);
	result.d = std::move(projected.d);
	result.cell = std::move(projected.cell);
	result.relief = std::move(projected.relief);
	m.scratchBeyond = std::move(projected.beyondRows);
	result.timingsMs["projection"] = msSince(t0);

	/* Projection filter (3.5). */
	t0 = Clock::now();
	Parts parts = m.partsStage(plan, result.relief);
	result.part = std::move(parts.part);
	result.appendagePoints = parts.appendagePoints;
	result.basePoints = parts.basePoints;
	result.endPoints = parts.endPoints;
	result.endLevelsMm = std::move(parts.endLevelsMm);
	result.baseIndex = std::move(parts.baseIndex);
	result.baseX = std::move(parts.baseX);
	result.baseY = std::move(parts.baseY);
	/* A fragment's interior face (part 4) and break faces (part 5) are not developed. */
	if (m.fragment) {
		result.exteriorPoints = m.faceCounts[0];
		result.interiorPoints = m.faceCounts[1];
		result.breakPoints = m.faceCounts[2];
		if (m.faces.size() == result.part.size()) {
			result.face = m.faces;
			for (size_t i = 0; i < result.part.size(); i++)
				if (m.faces[i] != static_cast<uint8_t>(Face::Exterior))
					result.part[i] = m.faces[i] == static_cast<uint8_t>(Face::Interior) ? 4 : 5;
		}
	}
	/* gamma, Dmax and the points kept (filter.h). */
	FilterOptions flo;
	flo.lo = options.filterLo;
	flo.hi = options.filterHi;
	flo.wallGapMm = plan.fits.wallGapMm;
	FilterResult filtered = filterPoints({result.d, result.relief, result.part, m.scratchBeyond}, flo);
	result.gamma = std::move(filtered.gamma);
	result.kept = std::move(filtered.kept);
	result.pointsKept = filtered.pointsKept;
	result.maxAbsD = filtered.maxAbsD;
	result.gammaDmaxMm = filtered.gammaDmaxMm;
	result.maxAbsRelief = filtered.maxAbsRelief;

	/* Distortion per cell (distortion.h). */
	DistortionResult distortion = measureDistortion(plan.patches, plan.developed, plan.peers, plan.rows, plan.cols);
	result.distortion = std::move(distortion.cells);
	result.distortionSummary = distortion.summary;

	/* Control points back in input coordinates. */
	const std::vector<Eigen::Vector3d> &P = plan.grid.P;
	result.controlPoints.resize(P.size());
	for (size_t k = 0; k < P.size(); k++)
		result.controlPoints[k] = m.rotation.transpose() * P[k] + m.axis.origin;
	result.timingsMs["filter_distortion"] = msSince(t0);
	if (m.fragment && m.faceCounts[1] > 0)
		m.measureThickness(result);
	if (m.interior)
		developInterior(m, options, result);
	logger->debug("unfolded {} points: eps {:.3f} mm, meridian {} points, max |D| {:.3f} mm", m.cloud.size(),
		      result.epsMm, result.meridianPoints, result.maxAbsD);
	return result;
}

void Unfolder::developInterior(Impl &m, const UnfoldOptions &options, UnfoldResult &result)
{
	/* The interior face: its own unfolding about the same axis (given), the same meridian (the
	 * fragment's middle, passed on, and the dial), rows, columns and filter. Then seen from
	 * inside the vessel: x mirrored, D and the relief along the interior's outward normal
	 * (towards the axis), so that a bump on the inner face stands up in its relief. */
	const auto t0 = Clock::now();
	UnfoldOptions io = options;
	io.axis.mode = AxisMode::Given;
	io.axis.point = m.axis.origin;
	io.axis.direction = m.axis.direction;
	io.progress = {};
	UnfoldResult inner = m.interior->run(io);
	if (!inner.status.ok()) {
		log::category("unfold")->warn("the fragment's interior face is not developed: {}", inner.status.message());
		return;
	}
	for (auto *v : {&inner.x, &inner.d, &inner.relief})
		for (float &f : *v)
			f = -f;
	for (auto *v : {&inner.developedControlPoints, &inner.developedControlPointsLeft})
		for (Eigen::Vector2d &p : *v)
			p.x() = -p.x();
	result.interiorIndex = m.interiorIndex;
	result.interior = std::make_shared<const UnfoldResult>(std::move(inner));
	result.timingsMs["interior"] = msSince(t0);
}

UnfoldResult unfoldCloud(const cloud::PointCloud &cloud, const UnfoldOptions &options)
{
	Unfolder unfolder;
	unfolder.setCloud(cloud);
	return unfolder.run(options);
}

} // namespace relicscan::unfold


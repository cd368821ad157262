#include "relicscan/unfold/section_fit.h"

#include <algorithm>
#include <array>
#include <cmath>

#include <Eigen/Dense>

#include "robust.h"

namespace relicscan::unfold {

namespace {

constexpr int kBins = 72;

int angleBin(double a)
{
	double t = std::fmod(a, 2.0 * M_PI);
	if (t < 0)
		t += 2.0 * M_PI;
	return std::min(kBins - 1, static_cast<int>(t / (2.0 * M_PI) * kBins));
}

void designRow(const SectionSample &s, int order, double *row)
{
	row[0] = 1.0;
	/* cos ka, sin ka by the angle-addition recurrence from one cos and sin (the rounding grows
	 * by about one ulp per order: 1e-15 at order 16). */
	const double c1 = std::cos(static_cast<double>(s.angle)), s1 = std::sin(static_cast<double>(s.angle));
	double ck = 1.0, sk = 0.0;
	for (int k = 1; k <= order; k++) {
		const double c = ck * c1 - sk * s1;
		sk = sk * c1 + ck * s1;
		ck = c;
		row[2 * k - 1] = ck;
		row[2 * k] = sk;
	}
	row[2 * order + 1] = s.offset;
	row[2 * order + 2] = double(s.offset) * s.offset;
}

/* Huber-weighted least squares of radius on the design; returns coefficients and the scale.
 * The design matrix is built once; each iteration is one weighted normal-equation product. */
Eigen::VectorXd huberFitAnyOrder(const std::vector<const SectionSample *> &data, int order, int iterations,
				 double &scale)
{
	const int m = 2 * order + 3;
	const Eigen::Index n = static_cast<Eigen::Index>(data.size());
	Eigen::MatrixXd X(n, m);
	Eigen::VectorXd y(n);
	double row[64];
	for (Eigen::Index i = 0; i < n; i++) {
		designRow(*data[i], order, row);
		X.row(i) = Eigen::Map<const Eigen::RowVectorXd>(row, m);
		y(i) = data[i]->radius;
	}
	Eigen::VectorXd x = Eigen::VectorXd::Zero(m), w = Eigen::VectorXd::Ones(n), res(n);
	std::vector<double> resv(static_cast<size_t>(n));
	scale = 0.0;
	for (int it = 0; it < iterations; it++) {
		Eigen::MatrixXd A = X.transpose() * w.asDiagonal() * X;
		A.diagonal().array() += 1e-9;
		const Eigen::VectorXd b = X.transpose() * (w.array() * y.array()).matrix();
		x = A.ldlt().solve(b);
		res = y - X * x;
		for (Eigen::Index i = 0; i < n; i++)
			resv[i] = res(i);
		scale = robustScale(resv);
		const double k = 1.345 * std::max(scale, 1e-6);
		for (Eigen::Index i = 0; i < n; i++)
			w(i) = std::abs(res(i)) <= k ? 1.0 : k / std::abs(res(i));
	}
	return x;
}

/* The same fit for M = 2 order + 3 terms known at compile time (the orders up to the default
 * 4): the normal equations' lower triangle summed row by row in fixed-size arrays as
 * robustLinearFit does (weightedNormalEquations, robust.h), instead of the general product
 * X^T diag(w) X (which also made a temporary of X's size every iteration). The sums are the
 * same up to their order of addition. */
template<int M>
Eigen::VectorXd huberFitFixed(const std::vector<const SectionSample *> &data, int iterations, double &scale)
{
	constexpr int kOrder = (M - 3) / 2;
	using Vec = Eigen::Matrix<double, M, 1>;
	using Mat = Eigen::Matrix<double, M, M>;
	const size_t n = data.size();
	std::vector<std::array<double, M>> X(n);
	std::vector<double> y(n), w(n, 1.0), res(n);
	double row[64];
	for (size_t i = 0; i < n; i++) {
		designRow(*data[i], kOrder, row);
		std::copy_n(row, M, X[i].data());
		y[i] = data[i]->radius;
	}
	Vec x = Vec::Zero();
	scale = 0.0;
	for (int it = 0; it < iterations; it++) {
		Mat A;
		Vec b;
		weightedNormalEquations<M>(X, y, w, A, b);
		x = A.ldlt().solve(b);
		linearResiduals<M>(X, y, x, res);
		scale = robustScale(res);
		const double k = 1.345 * std::max(scale, 1e-6);
		for (size_t i = 0; i < n; i++)
			w[i] = std::abs(res[i]) <= k ? 1.0 : k / std::abs(res[i]);
	}
	return Eigen::VectorXd(x);
}

Eigen::VectorXd huberFit(const std::vector<const SectionSample *> &data, int order, int iterations, double &scale)
{
	switch (order) {
	case 0:
		return huberFitFixed<3>(data, iterations, scale);
	case 1:
		return huberFitFixed<5>(data, iterations, scale);
	case 2:
		return huberFitFixed<7>(data, iterations, scale);
	case 3:
		return huberFitFixed<9>(data, iterations, scale);
	case 4:
		return huberFitFixed<11>(data, iterations, scale);
	default:
		return huberFitAnyOrder(data, order, iterations, scale);
	}
}

double evaluate(const Eigen::VectorXd &c, int order, double angle, double offset)
{
	SectionSample s{static_cast<float>(angle), static_cast<float>(offset), 0.0f};
	double row[64];
	designRow(s, order, row);
	return Eigen::Map<const Eigen::VectorXd>(row, 2 * order + 3).dot(c);
}

} // namespace

double SectionFitResult::radiusAt(double angleRad, double offsetMm) const
{
	if (!ok)
		return circleRadius + circleSlope * offsetMm;
	const int b = angleBin(angleRad);
	const bool near = covered.empty() || covered[b] || covered[(b + 1) % kBins] ||
			  covered[(b + kBins - 1) % kBins];
	if (!near)
		return circleRadius + circleSlope * offsetMm;
	return evaluate(coefficients, order, angleRad, offsetMm);
}

void AngleHarmonics::build(const std::vector<double> &anglesRad, int maxOrder)
{
	order = maxOrder;
	angles = anglesRad;
	cs.resize(angles.size() * 2 * order);
	double row[64];
	for (size_t k = 0; k < angles.size(); k++) {
		designRow({static_cast<float>(angles[k]), 0.0f, 0.0f}, order, row);
		std::copy(row + 1, row + 1 + 2 * order, cs.begin() + k * 2 * order);
	}
}

double SectionFitResult::radiusAt(const AngleHarmonics &h, size_t k, double offsetMm) const
{
	if (!ok || order > h.order)
		return order > h.order ? radiusAt(h.angles[k], offsetMm) : circleRadius + circleSlope * offsetMm;
	const int b = angleBin(h.angles[k]);
	const bool near = covered.empty() || covered[b] || covered[(b + 1) % kBins] ||
			  covered[(b + kBins - 1) % kBins];
	if (!near)
		return circleRadius + circleSlope * offsetMm;
	/* The row designRow would give: the recurrence's first terms do not depend on the order. */
	double row[64];
	row[0] = 1.0;
	std::copy_n(h.cs.begin() + k * 2 * h.order, 2 * order, row + 1);
	const float off = static_cast<float>(offsetMm);
	row[2 * order + 1] = off;
	row[2 * order + 2] = double(off) * off;
	return Eigen::Map<const Eigen::VectorXd>(row, 2 * order + 3).dot(coefficients);
}

SectionFitResult fitSection(const std::vector<SectionSample> &samplesIn, const SectionFitOptions &options)
{
	SectionFitResult result;
	result.covered.assign(kBins, 0);
	if (samplesIn.size() < 10)
		return result;
	const size_t stride = std::max<size_t>(1, samplesIn.size() / options.maxSamples);
	std::vector<const SectionSample *> samples;
	samples.reserve(samplesIn.size() / stride + 1);
	float offLo = 1e30f, offHi = -1e30f;
	for (size_t i = 0; i < samplesIn.size(); i += stride) {
		samples.push_back(&samplesIn[i]);
		offLo = std::min(offLo, samplesIn[i].offset);
		offHi = std::max(offHi, samplesIn[i].offset);
	}
	result.samplesUsed = samples.size();

	/* Outer envelope: the farthest sample per angular bin and offset quarter. */
	constexpr int kSub = 4;
	std::vector<const SectionSample *> envelope(kBins * kSub, nullptr);
	const float offSpan = std::max(offHi - offLo, 1e-6f);
	for (const SectionSample *s : samples) {
		const int b = angleBin(s->angle);
		result.covered[b] = 1;
		const int q = std::min(kSub - 1, static_cast<int>((s->offset - offLo) / offSpan * kSub));
		const SectionSample *&slot = envelope[b * kSub + q];
		if (!slot || s->radius > slot->radius)
			slot = s;
	}
	std::vector<const SectionSample *> env;
	for (const SectionSample *s : envelope)
		if (s)
			env.push_back(s);
	const int coveredBins = static_cast<int>(std::count(result.covered.begin(), result.covered.end(), 1));
	const double coverage = static_cast<double>(coveredBins) / kBins;
	int order = options.fourierOrder;
	if (coverage < 0.75)
		order = std::min(order, 1);
	if (coverage < 0.3)
		order = 0;
	while (order > 0 && static_cast<int>(env.size()) < 3 * (2 * order + 3))
		order--;
	if (static_cast<int>(env.size()) < 4)
		return result;

	double scale = 0.0;
	Eigen::VectorXd envFit = huberFit(env, order, 4, scale);

	/* The outer wall: samples not farther inside the envelope than a wall gap. */
	std::vector<const SectionSample *> outer;
	outer.reserve(samples.size());
	for (const SectionSample *s : samples)
		if (s->radius >= evaluate(envFit, order, s->angle, s->offset) - options.wallGapMm)
			outer.push_back(s);
	if (outer.size() < 8)
		outer = env;

	result.order = order;
	result.coefficients = huberFit(outer, order, 5, scale);
	result.scatterMm = scale;
	double circleScale = 0.0;
	Eigen::VectorXd circle = huberFit(outer, 0, 4, circleScale);
	result.circleRadius = circle(0);
	result.circleSlope = circle(1);
	result.ok = result.coefficients.allFinite() && std::isfinite(result.circleRadius);
	return result;
}

} // namespace relicscan::unfold

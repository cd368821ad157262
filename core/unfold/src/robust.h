#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include <Eigen/Dense>

namespace relicscan::unfold {

/* std::nth_element's contract on v[0, n): v[k] is the k-th smallest, none before it larger, none
 * after it smaller (the same value as std's: an order statistic is unique; the order of the rest
 * may differ). Quickselect with a branchless partition (a point's side is an add, not a jump: a
 * residual's side is a coin toss, and std's partition mispredicts half its branches), a median
 * of three pivots, the pivot's equals gathered when none is below it (many equal values), and
 * std::nth_element past 2 log2 n + 8 rounds (its worst case, not quickselect's). */
inline void selectInPlace(double *v, size_t n, size_t k)
{
	size_t lo = 0, hi = n; // v[k] is in [lo, hi)
	int rounds = 8;
	for (size_t m = n; m > 1; m >>= 1)
		rounds += 2;
	while (hi - lo > 24) {
		if (--rounds < 0) {
			std::nth_element(v + lo, v + k, v + hi);
			return;
		}
		/* The median of the first, middle and last as pivot, moved to lo. */
		const size_t a = lo, b = lo + (hi - lo) / 2, c = hi - 1;
		size_t p;
		if (v[a] < v[b])
			p = v[b] < v[c] ? b : (v[a] < v[c] ? c : a);
		else
			p = v[a] < v[c] ? a : (v[b] < v[c] ? c : b);
		std::swap(v[lo], v[p]);
		const double pivot = v[lo];
		/* [lo + 1, first) below the pivot, [first, read) not. */
		size_t first = lo + 1;
		for (size_t read = lo + 1; read < hi; read++) {
			const double x = v[read];
			v[read] = v[first];
			v[first] = x;
			first += x < pivot;
		}
		/* The pivot between the two parts. */
		const size_t at = first - 1;
		std::swap(v[lo], v[at]);
		if (k == at)
			return;
		if (k < at) {
			hi = at;
			continue;
		}
		if (at == lo) {
			/* None below the pivot: its equals next to it, so that many equal values end
			 * in one round. [at + 1, eq) equal to the pivot, [eq, read) above it. */
			size_t eq = at + 1;
			for (size_t read = at + 1; read < hi; read++) {
				const double x = v[read];
				v[read] = v[eq];
				v[eq] = x;
				eq += !(pivot < x);
			}
			if (k < eq)
				return;
			lo = eq;
			continue;
		}
		lo = at + 1;
	}
	/* A few left: insertion sort. */
	for (size_t i = lo + 1; i < hi; i++) {
		const double x = v[i];
		size_t j = i;
		for (; j > lo && x < v[j - 1]; j--)
			v[j] = v[j - 1];
		v[j] = x;
	}
}

/* Median of v, reordering it. */
inline double medianInPlace(std::vector<double> &v)
{
	if (v.empty())
		return 0.0;
	const size_t mid = v.size() / 2;
	selectInPlace(v.data(), v.size(), mid);
	double m = v[mid];
	if (v.size() % 2 == 0) {
		const double lower = *std::max_element(v.begin(), v.begin() + mid);
		m = 0.5 * (m + lower);
	}
	return m;
}

/* Median of a copy (values unchanged). */
inline double median(std::vector<double> v)
{
	return medianInPlace(v);
}

/* 1.4826 * median absolute deviation from the median: sigma for Gaussian data. The fits call it
 * every iteration: one scratch buffer per thread, no allocation. */
inline double robustScale(const std::vector<double> &v)
{
	if (v.size() < 2)
		return 0.0;
	thread_local std::vector<double> scratch;
	scratch.assign(v.begin(), v.end());
	const double m = medianInPlace(scratch);
	for (size_t i = 0; i < v.size(); i++)
		scratch[i] = std::abs(v[i] - m);
	return 1.4826 * medianInPlace(scratch);
}

/* The weighted least-squares normal equations of y ~ X coef: A = sum w x x^T (1e-9 added on the
 * diagonal), b = sum w x y, over the rows x of X (M terms each). The lower triangle is summed row
 * by row into one array of independent accumulators (no chain of dependent additions), the
 * upper mirrored from it. */
template<int M>
void weightedNormalEquations(const std::vector<std::array<double, M>> &X, const std::vector<double> &y,
			     const std::vector<double> &w, Eigen::Matrix<double, M, M> &A, Eigen::Matrix<double, M, 1> &b)
{
	constexpr int kSums = M * (M + 1) / 2 + M;
	double sums[kSums] = {};
	for (size_t i = 0; i < X.size(); i++) {
		const std::array<double, M> &x = X[i];
		int e = 0;
#pragma GCC unroll 16
		for (int p = 0; p < M; p++) {
			const double wp = w[i] * x[p];
			sums[e++] += wp * y[i];
#pragma GCC unroll 16
			for (int q = 0; q <= p; q++)
				sums[e++] += wp * x[q];
		}
	}
	int e = 0;
	for (int p = 0; p < M; p++) {
		b(p) = sums[e++];
		for (int q = 0; q <= p; q++)
			A(p, q) = A(q, p) = sums[e++];
	}
	A.diagonal().array() += 1e-9;
}

/* res = y - X coef, row by row. */
template<int M>
void linearResiduals(const std::vector<std::array<double, M>> &X, const std::vector<double> &y,
		     const Eigen::Matrix<double, M, 1> &coef, std::vector<double> &res)
{
	for (size_t i = 0; i < X.size(); i++) {
		double p = 0.0;
#pragma GCC unroll 16
		for (int t = 0; t < M; t++)
			p += X[i][t] * coef(t);
		res[i] = y[i] - p;
	}
}

/* Robust linear least squares y ~ X coef, with X's first column the constant: from the median
 * of y, three Huber iterations then three of Tukey's bisquare (c = 4.685 sigma, sigma at least
 * minScale), so that a minority far off (a handle in a section's slab) has no weight at all and
 * a Huber start from plain least squares (which such a minority drags) is not needed. res gets
 * the residuals, sigma their robust scale. M terms, the rows of X one array each: the weighted
 * normal equations are summed row by row in fixed-size matrices (the fits of the axis's slices
 * and of the appendages' slabs are hundreds of them on a few hundred samples each). */
template<int M>
Eigen::Matrix<double, M, 1> robustLinearFit(const std::vector<std::array<double, M>> &X, const std::vector<double> &y,
					    double minScale, std::vector<double> &res, double &sigma)
{
	using Vec = Eigen::Matrix<double, M, 1>;
	using Mat = Eigen::Matrix<double, M, M>;
	const size_t n = X.size();
	Vec coef = Vec::Zero();
	res.assign(y.begin(), y.end());
	coef(0) = medianInPlace(res);
	std::vector<double> w(n);
	linearResiduals<M>(X, y, coef, res);
	for (int it = 0; it < 6; it++) {
		sigma = std::max(robustScale(res), minScale);
		const double k = (it < 3 ? 1.345 : 4.685) * sigma;
		if (it < 3) {
			for (size_t i = 0; i < n; i++) {
				const double a = std::abs(res[i]);
				w[i] = a <= k ? 1.0 : k / a;
			}
		} else {
			for (size_t i = 0; i < n; i++) {
				const double u = res[i] / k, v = 1.0 - u * u;
				w[i] = std::abs(u) < 1.0 ? v * v : 0.0;
			}
		}
		Mat A;
		Vec b;
		weightedNormalEquations<M>(X, y, w, A, b);
		const Vec next = A.ldlt().solve(b);
		if (!next.allFinite())
			break;
		coef = next;
		linearResiduals<M>(X, y, coef, res);
	}
	sigma = robustScale(res);
	return coef;
}

} // namespace relicscan::unfold

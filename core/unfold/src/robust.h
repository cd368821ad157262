#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Dense>

namespace relicscan::unfold {

/* Median of v, reordering it. */
inline double medianInPlace(std::vector<double> &v)
{
	if (v.empty())
		return 0.0;
	const size_t mid = v.size() / 2;
	std::nth_element(v.begin(), v.begin() + mid, v.end());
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

/* Robust linear least squares y ~ X coef, with X's first column the constant: from the median
 * of y, three Huber iterations then three of Tukey's bisquare (c = 4.685 sigma, sigma at least
 * minScale), so that a minority far off (a handle in a section's slab) has no weight at all and
 * a Huber start from plain least squares (which such a minority drags) is not needed. res gets
 * the residuals, sigma their robust scale. */
inline Eigen::VectorXd robustLinearFit(const Eigen::MatrixXd &X, const Eigen::VectorXd &y, double minScale,
				       Eigen::VectorXd &res, double &sigma)
{
	const Eigen::Index n = X.rows(), m = X.cols();
	Eigen::VectorXd coef = Eigen::VectorXd::Zero(m);
	std::vector<double> resv(static_cast<size_t>(n));
	for (Eigen::Index i = 0; i < n; i++)
		resv[i] = y(i);
	coef(0) = median(resv);
	res = y - X * coef;
	Eigen::VectorXd w(n);
	for (int it = 0; it < 6; it++) {
		for (Eigen::Index i = 0; i < n; i++)
			resv[i] = res(i);
		sigma = std::max(robustScale(resv), minScale);
		if (it < 3) {
			const double k = 1.345 * sigma;
			for (Eigen::Index i = 0; i < n; i++)
				w(i) = std::abs(res(i)) <= k ? 1.0 : k / std::abs(res(i));
		} else {
			const double c = 4.685 * sigma;
			for (Eigen::Index i = 0; i < n; i++) {
				const double u = res(i) / c;
				w(i) = std::abs(u) < 1.0 ? (1.0 - u * u) * (1.0 - u * u) : 0.0;
			}
		}
		Eigen::MatrixXd A = X.transpose() * w.asDiagonal() * X;
		A.diagonal().array() += 1e-9;
		const Eigen::VectorXd next = A.ldlt().solve(X.transpose() * (w.array() * y.array()).matrix());
		if (!next.allFinite())
			break;
		coef = next;
		res = y - X * coef;
	}
	for (Eigen::Index i = 0; i < n; i++)
		resv[i] = res(i);
	sigma = robustScale(resv);
	return coef;
}

} // namespace relicscan::unfold

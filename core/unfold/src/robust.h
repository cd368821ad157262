#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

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

} // namespace relicscan::unfold

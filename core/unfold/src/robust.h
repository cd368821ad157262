#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace relicscan::unfold {

/* Median of a copy (values unchanged). */
inline double median(std::vector<double> v)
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

/* 1.4826 * median absolute deviation from the median: sigma for Gaussian data. */
inline double robustScale(const std::vector<double> &v)
{
	if (v.size() < 2)
		return 0.0;
	const double m = median(v);
	std::vector<double> dev(v.size());
	for (size_t i = 0; i < v.size(); i++)
		dev[i] = std::abs(v[i] - m);
	return 1.4826 * median(std::move(dev));
}

} // namespace relicscan::unfold

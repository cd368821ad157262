#pragma once

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "relicscan/cloud/point_cloud.h"

namespace relicscan::cloud {

/* A synthetic relic of revolution about Z with a known development: the tests' truth and the
 * built-in demo's relic. Header-only, no PCL. */
struct RelicSpec {
	std::function<double(double)> radius; // r(z), z in [0, height]
	double heightMm = 120.0;
	size_t points = 200000;
	/* Relief along the smooth surface's outward normal, as a function of (theta, z). */
	std::function<double(double, double)> relief;
	double noiseMm = 0.0;
	double innerWallMm = 0.0; // > 0: add an inner wall this far inside (thickness)
	unsigned seed = 1;
	bool colour = false;
	/* Colour as a function of (theta, z); the default is a smooth test pattern. */
	std::function<Rgb(double, double)> colourAt;
};

struct SyntheticRelic {
	PointCloud cloud;
	std::vector<double> theta, z, s; // truth per point (s: arc length of the profile from z = 0)
	std::vector<double> radiusAt;    // r(z) of the smooth surface at the point
	std::vector<double> relief;      // true relief per point
	std::vector<uint8_t> inner;      // 1 for points on the inner wall
};

inline SyntheticRelic makeRelic(const RelicSpec &spec)
{
	SyntheticRelic out;
	std::mt19937 rng(spec.seed);
	std::uniform_real_distribution<double> uni(0.0, 1.0);
	std::normal_distribution<double> noise(0.0, 1.0);
	/* Arc length table of the profile. */
	const int kTable = 4000;
	std::vector<double> arc(kTable + 1, 0.0), maxW(1, 0.0);
	auto rz = [&](double z) { return spec.radius(z); };
	double wMax = 0.0;
	for (int k = 1; k <= kTable; k++) {
		const double z0 = spec.heightMm * (k - 1) / kTable, z1 = spec.heightMm * k / kTable;
		arc[k] = arc[k - 1] + std::hypot(z1 - z0, rz(z1) - rz(z0));
	}
	for (int k = 0; k <= kTable; k++) {
		const double z = spec.heightMm * k / kTable, h = 1e-4;
		const double dr = (rz(std::min(spec.heightMm, z + h)) - rz(std::max(0.0, z - h))) / (2 * h);
		wMax = std::max(wMax, rz(z) * std::sqrt(1 + dr * dr));
	}
	auto arcAt = [&](double z) {
		const double f = z / spec.heightMm * kTable;
		const int k = std::clamp(static_cast<int>(f), 0, kTable - 1);
		return arc[k] + (f - k) * (arc[k + 1] - arc[k]);
	};
	const size_t total = spec.points;
	while (out.cloud.points.size() < total) {
		const double z = uni(rng) * spec.heightMm, th = (uni(rng) * 2.0 - 1.0) * M_PI;
		const double h = 1e-4;
		const double dr = (rz(std::min(spec.heightMm, z + h)) - rz(std::max(0.0, z - h))) / (2 * h);
		const double w = rz(z) * std::sqrt(1 + dr * dr);
		if (uni(rng) * wMax > w)
			continue; // uniform over the surface area
		const bool inner = spec.innerWallMm > 0.0 && uni(rng) < 0.4;
		/* Outward normal of the profile in (r, z): (1, -dr) normalised. */
		const double nl = std::sqrt(1 + dr * dr);
		const double nr = 1.0 / nl, nz = -dr / nl;
		const double rel = (!inner && spec.relief) ? spec.relief(th, z) : 0.0;
		double r = rz(z), zz = z;
		if (inner) {
			r -= spec.innerWallMm * nr;
			zz -= spec.innerWallMm * nz;
		} else {
			r += rel * nr;
			zz += rel * nz;
		}
		Eigen::Vector3d p(r * std::cos(th), r * std::sin(th), zz);
		if (spec.noiseMm > 0)
			p += spec.noiseMm * Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
		out.cloud.points.push_back(p.cast<float>());
		if (spec.colour)
			out.cloud.colors.push_back(spec.colourAt ? spec.colourAt(th, z)
								  : Rgb{static_cast<uint8_t>(128 + 100 * std::cos(th)),
									static_cast<uint8_t>(255 * z / spec.heightMm), 60});
		out.theta.push_back(th);
		out.z.push_back(z);
		out.s.push_back(arcAt(z));
		out.radiusAt.push_back(rz(z));
		out.relief.push_back(rel);
		out.inner.push_back(inner);
	}
	return out;
}

/* Moves a cloud rigidly: p' = R p + t. */
inline void transformCloud(PointCloud &cloud, const Eigen::Matrix3d &R, const Eigen::Vector3d &t)
{
	for (auto &p : cloud.points)
		p = (R * p.cast<double>() + t).cast<float>();
}

} // namespace relicscan::cloud

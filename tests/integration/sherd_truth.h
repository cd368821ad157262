#pragma once
/* A scanned sherd against the virtual rig's truth (sim::SherdSurface): how far its points lie from
 * the solid, how much of the true outer and inner faces they cover, and how far an axis is from
 * the sherd's own. */
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/sim/sherd_surface.h"

namespace relicscan::test
{

/* The jar rim sherd the station tests scan: 70 deg of a jar's shoulder, neck and rim (60 mm high,
 * the rim 104 mm across, a smooth profile sampled every 2 mm), 6 mm thick, standing in its holder
 * 12 mm above the plate, leant back 10 deg and rolled 5 deg: its own axis is 11 deg off the
 * turntable's and 53 mm from it at its middle. The shoulder r = 57 + 9 cos(pi (z - 55) / 33) up to
 * z = 88 (66 mm at z = 55, 48 at the neck), then the rim flares as 48 + 4 (1 - cos(pi (z - 88) /
 * 24)) to 52 at z = 100. */
inline std::string jarRimSherdToml()
{
	std::string prof = "[sherd]\nprofile = [";
	for (int z = 0; z <= 100; z += 2) {
		const double r = z <= 22 ? 48.0
		    : z <= 88		 ? 57.0 + 9.0 * std::cos(M_PI * (z - 55) / 33.0)
					 : 48.0 + 4.0 * (1.0 - std::cos(M_PI * (z - 88) / 24.0));
		prof += (z ? ", [" : "[") + std::to_string(z) + ", " + std::to_string(r) + "]";
	}
	return prof
	    + "]\narc_deg = 70\nz_mm = [40, 100]\nthickness_mm = 6\ntilt_deg = 10\nroll_deg = "
	      "5\nlift_mm = 12\n";
}
constexpr double kJarRimSherdRimDiameterMm = 104.0, kJarRimSherdArcDeg = 70.0;

struct SherdFigures {
	size_t points = 0;
	size_t onSherd = 0; // within 1 mm of the solid
	size_t nearHolder = 0; // not on the sherd, within 2 mm of the holder's block
	double rmsMm = 0.0; // of the points on the sherd, to its surface
	double p99Mm = 0.0;
	size_t byFace[6] = {}; // the points on the sherd by their nearest face
	double outerCoverage
	    = 0.0; // share of the true outer face's area within `within` of a point
	double innerCoverage = 0.0;
	size_t outerSamples = 0, innerSamples = 0;
};

/* Samples every face at 0.2 mm; a sample is covered when a point lies within `within` mm. */
inline SherdFigures measureSherd(
    const cloud::PointCloud &c, const sim::SherdSurface &s, double within)
{
	SherdFigures f;
	f.points = c.size();
	std::vector<double> d;
	const Eigen::Vector2d hc = s.holderCentre();
	for (const Eigen::Vector3f &p : c.points) {
		sim::SherdSurface::Face face;
		const double dist = s.distance(p.cast<double>(), &face);
		if (dist > 1.0) {
			if (p.z() < s.holderTopMm() + 2.0
			    && (p.head<2>().cast<double>() - hc).norm() < 40.0)
				f.nearHolder++;
			continue;
		}
		f.onSherd++;
		f.byFace[static_cast<int>(face)]++;
		d.push_back(dist);
	}
	double ss = 0;
	for (double x : d)
		ss += x * x;
	f.rmsMm = std::sqrt(ss / std::max<size_t>(d.size(), 1));
	if (!d.empty()) {
		const size_t k = d.size() * 99 / 100;
		std::nth_element(d.begin(), d.begin() + static_cast<long>(k), d.end());
		f.p99Mm = d[k];
	}
	/* A hash grid of the points, cells of `within`: a sample's neighbours are in the 27 cells
	 * around its own. */
	auto key = [&](const Eigen::Vector3d &p) {
		const int64_t x = static_cast<int64_t>(std::floor(p.x() / within)) + (1 << 20),
			      y = static_cast<int64_t>(std::floor(p.y() / within)) + (1 << 20),
			      z = static_cast<int64_t>(std::floor(p.z() / within)) + (1 << 20);
		return (x << 42) | (y << 21) | z;
	};
	std::unordered_map<int64_t, std::vector<uint32_t>> grid;
	for (size_t i = 0; i < c.size(); ++i)
		grid[key(c.points[i].cast<double>())].push_back(static_cast<uint32_t>(i));
	auto covered = [&](const Eigen::Vector3d &q) {
		for (int dx = -1; dx <= 1; ++dx)
			for (int dy = -1; dy <= 1; ++dy)
				for (int dz = -1; dz <= 1; ++dz) {
					const auto it = grid.find(
					    key(q + within * Eigen::Vector3d(dx, dy, dz)));
					if (it == grid.end())
						continue;
					for (uint32_t i : it->second)
						if ((c.points[i].cast<double>() - q).norm()
						    <= within)
							return true;
				}
		return false;
	};
	for (auto [face, share, n] :
	    {std::tuple {sim::SherdSurface::Face::Outer, &f.outerCoverage, &f.outerSamples},
		std::tuple {sim::SherdSurface::Face::Inner, &f.innerCoverage, &f.innerSamples}}) {
		const std::vector<Eigen::Vector3d> samples = s.sampleFace(face, 0.2);
		size_t hit = 0;
		for (const Eigen::Vector3d &q : samples)
			hit += covered(q);
		*n = samples.size();
		*share = samples.empty() ? 0.0 : double(hit) / samples.size();
	}
	return f;
}

struct AxisError {
	double deg = 0.0; // between the directions (either sense)
	double mm = 0.0; // of the true axis' point at the sherd's middle height from the line
};

inline AxisError axisError(
    const Eigen::Vector3d &point, const Eigen::Vector3d &direction, const sim::SherdSurface &s)
{
	AxisError e;
	const Eigen::Vector3d u = direction.normalized(), t = s.axisDirection();
	e.deg = std::acos(std::min(1.0, std::fabs(u.dot(t)))) * 180.0 / M_PI;
	const Eigen::Vector3d mid = s.axisPoint() + 0.5 * (s.z0() + s.z1()) * t;
	const Eigen::Vector3d w = mid - point;
	e.mm = (w - w.dot(u) * u).norm();
	return e;
}

} // namespace relicscan::test

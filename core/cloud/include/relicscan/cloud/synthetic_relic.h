#pragma once

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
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
	/* What excavations find besides a clean wall (all off by default; the wall's points and their
	 * random draws are the same with or without them, the extras are appended after them, at the
	 * wall's density). */
	double ovality = 0.0;      // sections r(z) (1 + ovality cos 2 theta): 0.075 is 15 % out of round
	double baseRadiusMm = 0.0; // > 0: a flat base disk at z = 0 out to this radius
	double lidRadiusMm = 0.0;  // > 0: a flat lid at z = height out to this radius
	double endInsetMm = 0.0;   // the base and the lid this far inside the wall's ends (a can's recessed ends)
	std::vector<double> handleAnglesDeg; // loop handles (a tube bent in a half circle) at these angles
	double handleZMm = 0.0;              // the handles' middle height (0: half-way up)
	double handleSpanMm = 50.0;          // the height between a handle's two roots
	double handleThicknessMm = 10.0;     // the tube's diameter
};

/* What each point of a synthetic relic is. */
enum class RelicPart : uint8_t { Wall = 0, Inner = 1, Base = 2, Lid = 3, Handle = 4 };

struct SyntheticRelic {
	PointCloud cloud;
	std::vector<double> theta, z, s; // truth per point (s: arc length of the profile from z = 0)
	std::vector<double> radiusAt;    // r(z) of the smooth surface at the point
	std::vector<double> relief;      // true relief per point
	std::vector<uint8_t> inner;      // 1 for points on the inner wall
	std::vector<uint8_t> part;       // RelicPart per point
	/* The true developed x of a wall point on its section: the arc length along the section from
	 * angle 0 (r(z) theta for a round relic; for an oval one r(z) G(theta)). */
	std::vector<double> arc;
	/* G(theta) of the oval sections (theta itself when round): arc = r(z) G(theta). */
	std::function<double(double)> sectionArc;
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
	/* Oval sections: g(theta) = 1 + e cos 2 theta; the arc along a section is r(z) G(theta). */
	const double e = spec.ovality;
	auto g = [e](double th) { return 1.0 + e * std::cos(2.0 * th); };
	constexpr int kArcTable = 4096;
	auto arcTable = std::make_shared<std::vector<double>>(kArcTable + 1, 0.0); // G over [-pi, pi]
	for (int k = 1; k <= kArcTable; k++) {
		const double t = -M_PI + 2.0 * M_PI * (k - 0.5) / kArcTable;
		const double gp = -2.0 * e * std::sin(2.0 * t);
		(*arcTable)[k] = (*arcTable)[k - 1] + std::hypot(g(t), gp) * 2.0 * M_PI / kArcTable;
	}
	const double arcMid = (*arcTable)[kArcTable / 2];
	out.sectionArc = [e, arcTable, arcMid](double th) {
		if (e == 0.0)
			return th;
		const double f = std::clamp((th + M_PI) / (2.0 * M_PI) * kArcTable, 0.0, double(kArcTable));
		const int k = std::min(kArcTable - 1, static_cast<int>(f));
		return (*arcTable)[k] + (f - k) * ((*arcTable)[k + 1] - (*arcTable)[k]) - arcMid;
	};
	const double gMax = 1.0 + 3.0 * std::abs(e); // bounds sqrt(g^2 + g'^2)
	const size_t total = spec.points;
	while (out.cloud.points.size() < total) {
		const double z = uni(rng) * spec.heightMm, th = (uni(rng) * 2.0 - 1.0) * M_PI;
		const double h = 1e-4;
		const double dr = (rz(std::min(spec.heightMm, z + h)) - rz(std::max(0.0, z - h))) / (2 * h);
		double w = rz(z) * std::sqrt(1 + dr * dr);
		if (e != 0.0)
			w *= std::hypot(g(th), 2.0 * e * std::sin(2.0 * th)) / gMax;
		if (uni(rng) * wMax > w)
			continue; // uniform over the surface area
		const bool inner = spec.innerWallMm > 0.0 && uni(rng) < 0.4;
		/* Outward normal of the profile in (r, z): (1, -dr) normalised. */
		const double nl = std::sqrt(1 + dr * dr);
		const double nr = 1.0 / nl, nz = -dr / nl;
		const double rel = (!inner && spec.relief) ? spec.relief(th, z) : 0.0;
		double r = rz(z) * (e != 0.0 ? g(th) : 1.0), zz = z;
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
		out.part.push_back(static_cast<uint8_t>(inner ? RelicPart::Inner : RelicPart::Wall));
		out.arc.push_back(rz(z) * out.sectionArc(th));
	}

	/* The extras at the wall's density: points per mm^2 of the outer wall (the inner one takes
	 * 40 % of the points when present). */
	double wallArea = 0.0;
	for (int k = 0; k < kTable; k++) {
		const double z0 = spec.heightMm * k / kTable, z1 = spec.heightMm * (k + 1) / kTable;
		wallArea += M_PI * (rz(z0) + rz(z1)) * std::hypot(z1 - z0, rz(z1) - rz(z0));
	}
	const double density = total * (spec.innerWallMm > 0.0 ? 0.6 : 1.0) / std::max(wallArea, 1e-9);
	auto addPoint = [&](const Eigen::Vector3d &p0, RelicPart part, double th, double z) {
		Eigen::Vector3d p = p0;
		if (spec.noiseMm > 0)
			p += spec.noiseMm * Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
		out.cloud.points.push_back(p.cast<float>());
		if (spec.colour)
			out.cloud.colors.push_back(Rgb{90, 90, 90});
		out.theta.push_back(th);
		out.z.push_back(z);
		out.s.push_back(-1.0);
		out.radiusAt.push_back(std::hypot(p0.x(), p0.y()));
		out.relief.push_back(0.0);
		out.inner.push_back(0);
		out.part.push_back(static_cast<uint8_t>(part));
		out.arc.push_back(0.0);
	};
	auto addDisk = [&](double radius, double z, RelicPart part) {
		const size_t count = static_cast<size_t>(density * M_PI * radius * radius);
		for (size_t k = 0; k < count; k++) {
			const double rr = radius * std::sqrt(uni(rng)), th = (uni(rng) * 2.0 - 1.0) * M_PI;
			addPoint({rr * std::cos(th), rr * std::sin(th), z}, part, th, z);
		}
	};
	if (spec.baseRadiusMm > 0.0)
		addDisk(spec.baseRadiusMm, spec.endInsetMm, RelicPart::Base);
	if (spec.lidRadiusMm > 0.0)
		addDisk(spec.lidRadiusMm, spec.heightMm - spec.endInsetMm, RelicPart::Lid);
	/* A handle: a tube of the given thickness around a half circle in the plane of the axis and
	 * the handle's direction, whose ends sit on the wall; points inside the wall are left out. */
	const double hz = spec.handleZMm > 0.0 ? spec.handleZMm : 0.5 * spec.heightMm;
	for (double angleDeg : spec.handleAnglesDeg) {
		const double phi = angleDeg * M_PI / 180.0, bend = 0.5 * spec.handleSpanMm;
		const double tube = 0.5 * spec.handleThicknessMm;
		const Eigen::Vector3d er(std::cos(phi), std::sin(phi), 0.0), et(-std::sin(phi), std::cos(phi), 0.0);
		const Eigen::Vector3d ez = Eigen::Vector3d::UnitZ();
		const double root = rz(hz);
		const size_t count = static_cast<size_t>(density * 2.0 * M_PI * tube * M_PI * bend);
		for (size_t k = 0; k < count; k++) {
			const double t = M_PI * uni(rng), a = 2.0 * M_PI * uni(rng);
			const Eigen::Vector3d c = (root + bend * std::sin(t)) * er + (hz + bend * std::cos(t)) * ez;
			const Eigen::Vector3d p = c + tube * (std::cos(a) * (std::sin(t) * er + std::cos(t) * ez) + std::sin(a) * et);
			const double pz = p.z();
			if (pz < 0.0 || pz > spec.heightMm || std::hypot(p.x(), p.y()) < rz(pz))
				continue;
			addPoint(p, RelicPart::Handle, std::atan2(p.y(), p.x()), pz);
		}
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

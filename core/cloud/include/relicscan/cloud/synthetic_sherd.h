#pragma once

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "relicscan/cloud/point_cloud.h"

namespace relicscan::cloud
{

/* A synthetic sherd: a piece of the wall of a vessel of revolution about Z, between two angles
 * and two heights, with its exterior face (the profile r(z), plus relief along its outward
 * normal), its interior face (the profile moved a thickness in along the normal) and its four
 * break faces (the two ends of its arc, its top and its bottom edge), then moved as it lies on a
 * scanner's table. The tests' truth for the axis of a fragment, its faces and its rim.
 * Header-only, no PCL. */
struct SherdSpec {
	std::function<double(double)> radius; // r(z) of the exterior, z in [z0, z1]
	double z0Mm = 0.0, z1Mm = 60.0; // the sherd's heights on the vessel
	double arcDeg = 80.0; // the arc it covers, centred on thetaMidDeg
	double thetaMidDeg = 0.0;
	double thicknessMm = 6.0; // 0: the exterior face alone
	/* How far the top and the bottom edges wander below (above) z1 (z0), smoothly along the arc:
	 * 0 leaves an edge a level circle (a rim's lip); a real break is not level. */
	double topRoughnessMm = 0.0, bottomRoughnessMm = 0.0;
	bool breaks = true; // the break faces (with a thickness)
	/* Relief along the exterior's outward normal, as a function of (theta, z). */
	std::function<double(double, double)> relief;
	size_t points = 100000; // about, over all faces at one density
	double noiseMm = 0.0;
	unsigned seed = 1;
	bool normals = true; // the exact normals (out of the material) in cloud.normals
	/* The pose: p' = R p + t (R: a tilt about X by tiltDeg, then a turn about Z by yawDeg). */
	double tiltDeg = 0.0, yawDeg = 0.0;
	Eigen::Vector3d offsetMm = Eigen::Vector3d::Zero();
};

/* What each point of a synthetic sherd is. */
enum class SherdFace : uint8_t { Exterior = 0, Interior = 1, Break = 2 };

struct SyntheticSherd {
	PointCloud cloud;
	std::vector<uint8_t> face; // SherdFace per point
	std::vector<double> theta,
	    z; // truth per point, in the vessel's frame (z: the profile's height)
	std::vector<double> relief; // true relief per exterior point (0 elsewhere)
	/* The vessel's axis in the cloud's frame: the point of z = 0 on it and its direction (+Z of
	 * the vessel, towards the rim). */
	Eigen::Vector3d axisPoint = Eigen::Vector3d::Zero();
	Eigen::Vector3d axisDirection = Eigen::Vector3d::UnitZ();
	Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity(); // the pose
	Eigen::Vector3d translation = Eigen::Vector3d::Zero();
	size_t counts[3] = {0, 0, 0}; // points per face
};

inline SyntheticSherd makeSherd(const SherdSpec &spec)
{
	SyntheticSherd out;
	std::mt19937 rng(spec.seed);
	std::uniform_real_distribution<double> uni(0.0, 1.0);
	std::normal_distribution<double> noise(0.0, 1.0);
	const double deg = M_PI / 180.0;
	const double th0 = (spec.thetaMidDeg - 0.5 * spec.arcDeg) * deg,
		     th1 = (spec.thetaMidDeg + 0.5 * spec.arcDeg) * deg;
	const double z0 = spec.z0Mm, z1 = spec.z1Mm, T = spec.thicknessMm;
	auto slope = [&](double z) {
		const double h = 1e-4;
		return (spec.radius(std::min(z1, z + h)) - spec.radius(std::max(z0, z - h)))
		    / (std::min(z1, z + h) - std::max(z0, z - h));
	};
	/* The profile's outward normal in (r, z) at height z: (1, -r') normalised. */
	auto profileNormal = [&](double z) {
		const double dr = slope(z), l = std::sqrt(1.0 + dr * dr);
		return Eigen::Vector2d(1.0 / l, -dr / l);
	};
	const Eigen::Matrix3d R = (Eigen::AngleAxisd(spec.yawDeg * deg, Eigen::Vector3d::UnitZ())
	    * Eigen::AngleAxisd(spec.tiltDeg * deg, Eigen::Vector3d::UnitX()))
				      .toRotationMatrix();
	out.rotation = R;
	out.translation = spec.offsetMm;
	out.axisPoint = spec.offsetMm;
	out.axisDirection = R.col(2);

	/* Areas, for one density over all faces. */
	const int kSteps = 400;
	double aExt = 0.0, aInt = 0.0, lenProfile = 0.0, wMax = 0.0;
	for (int k = 0; k < kSteps; k++) {
		const double za = z0 + (z1 - z0) * k / kSteps,
			     zb = z0 + (z1 - z0) * (k + 1) / kSteps, zm = 0.5 * (za + zb);
		const double ds = std::hypot(zb - za, spec.radius(zb) - spec.radius(za));
		const Eigen::Vector2d n = profileNormal(zm);
		aExt += spec.radius(zm) * ds;
		aInt += std::max(0.0, spec.radius(zm) - T * n.x()) * ds;
		lenProfile += ds;
		wMax = std::max(wMax, spec.radius(zm) * std::sqrt(1.0 + slope(zm) * slope(zm)));
	}
	const double arc = th1 - th0;
	aExt *= arc;
	aInt *= arc;
	const bool thick = T > 0.0;
	const double nTop = profileNormal(z1).x(), nBottom = profileNormal(z0).x();
	const double aTop
	    = thick && spec.breaks ? T * arc * (spec.radius(z1) - 0.5 * T * nTop) : 0.0;
	const double aBottom
	    = thick && spec.breaks ? T * arc * (spec.radius(z0) - 0.5 * T * nBottom) : 0.0;
	const double aSide = thick && spec.breaks ? T * lenProfile : 0.0; // each of the two ends
	const double aAll = aExt + (thick ? aInt : 0.0) + aTop + aBottom + 2.0 * aSide;
	const double density = spec.points / std::max(aAll, 1e-9);

	/* The edges' heights along the arc: a smooth wander in [0, 1] of the roughness, of the
	 * seed's phases. */
	std::mt19937 phases(spec.seed ^ 0x9e3779b9u); // apart, so the points stay the seed's
	const double ph1 = 2.0 * M_PI * uni(phases), ph2 = 2.0 * M_PI * uni(phases);
	auto wander = [&](double th, double phase) {
		const double t = (th - th0) / std::max(arc, 1e-9) * 2.0 * M_PI;
		return 0.5 + 0.3 * std::sin(3.0 * t + phase) + 0.2 * std::sin(7.0 * t + 2.0 * phase);
	};
	auto zTop = [&](double th) { return z1 - spec.topRoughnessMm * wander(th, ph1); };
	auto zBottom = [&](double th) { return z0 + spec.bottomRoughnessMm * wander(th, ph2); };
	auto add = [&](Eigen::Vector3d p, Eigen::Vector3d n, SherdFace f, double th, double z,
		       double rel) {
		if (spec.noiseMm > 0.0)
			p += spec.noiseMm * Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
		out.cloud.points.push_back((R * p + spec.offsetMm).cast<float>());
		if (spec.normals)
			out.cloud.normals.push_back((R * n).normalized().cast<float>());
		out.face.push_back(static_cast<uint8_t>(f));
		out.theta.push_back(th);
		out.z.push_back(z);
		out.relief.push_back(rel);
		out.counts[static_cast<int>(f)]++;
	};
	auto at = [](double r, double th, double z) {
		return Eigen::Vector3d(r * std::cos(th), r * std::sin(th), z);
	};
	auto radialDir = [](Eigen::Vector2d n, double th) {
		return Eigen::Vector3d(n.x() * std::cos(th), n.x() * std::sin(th), n.y());
	};

	/* The exterior and interior faces: uniform over the area (rejection on r sqrt(1 + r'^2)).
	 */
	for (int faceIndex = 0; faceIndex < (thick ? 2 : 1); faceIndex++) {
		const bool interior = faceIndex == 1;
		const size_t want = static_cast<size_t>(density * (interior ? aInt : aExt));
		size_t made = 0;
		while (made < want) {
			const double z = z0 + uni(rng) * (z1 - z0), th = th0 + uni(rng) * arc;
			const double w = spec.radius(z) * std::sqrt(1.0 + slope(z) * slope(z));
			if (uni(rng) * wMax > w || z > zTop(th) || z < zBottom(th))
				continue;
			const Eigen::Vector2d n = profileNormal(z);
			if (interior) {
				const double r = spec.radius(z) - T * n.x(), zz = z - T * n.y();
				add(at(r, th, zz), -radialDir(n, th), SherdFace::Interior, th, z,
				    0.0);
			} else {
				/* The relief moves the point along the normal; the normal is the
				 * smooth surface's (exact for the tests' small reliefs). */
				const double rel = spec.relief ? spec.relief(th, z) : 0.0;
				add(at(spec.radius(z) + rel * n.x(), th, z + rel * n.y()),
				    radialDir(n, th), SherdFace::Exterior, th, z, rel);
			}
			made++;
		}
	}
	if (!thick || !spec.breaks)
		return out;
	/* The top and bottom edges: the segment from the exterior to the interior point of the
	 * profile's end, swept over the arc; normal along the profile's tangent, out of the piece.
	 */
	for (int end = 0; end < 2; end++) {
		const size_t want = static_cast<size_t>(density * (end == 0 ? aBottom : aTop));
		for (size_t k = 0; k < want; k++) {
			const double depth = T * uni(rng), th = th0 + uni(rng) * arc;
			const double z = end == 0 ? zBottom(th) : zTop(th);
			const Eigen::Vector2d n = profileNormal(z), t(-n.y(), n.x()); // t: up the profile
			const Eigen::Vector2d outward = end == 0 ? Eigen::Vector2d(-t) : t;
			const double r = spec.radius(z) - depth * n.x(), zz = z - depth * n.y();
			add(at(r, th, zz), radialDir(outward, th), SherdFace::Break, th, z, 0.0);
		}
	}
	/* The two ends of the arc: the wall's cross-section at theta0 and theta1; normal along the
	 * section's tangent, out of the piece. */
	for (int end = 0; end < 2; end++) {
		const double th = end == 0 ? th0 : th1;
		const Eigen::Vector3d tangent(-std::sin(th), std::cos(th), 0.0);
		const size_t want = static_cast<size_t>(density * aSide);
		for (size_t k = 0; k < want; k++) {
			const double z = zBottom(th) + uni(rng) * (zTop(th) - zBottom(th)),
				     depth = T * uni(rng);
			const Eigen::Vector2d n = profileNormal(z);
			const double r = spec.radius(z) - depth * n.x(), zz = z - depth * n.y();
			add(at(r, th, zz), end == 0 ? Eigen::Vector3d(-tangent) : tangent,
			    SherdFace::Break, th, z, 0.0);
		}
	}
	return out;
}

} // namespace relicscan::cloud

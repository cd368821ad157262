#pragma once

#include <vector>

#include <Eigen/Core>

#include "relicscan/sim/scene.h"

namespace relicscan::sim {

struct SurfaceHit {
	double t = 0.0;
	Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
	Eigen::Vector3f albedo = Eigen::Vector3f::Zero(); // linear RGB reflectance
	bool side = false;                                 // on the side wall (not the lid)
};

/* The relic's true surface: the solid of revolution of the profile, displaced outward by the
 * relief h(theta, z) along the smooth surface's normal (to first order in h, i.e. the radius at
 * height z becomes r(z) + h * sqrt(1 + r'(z)^2)), closed by a flat lid at the top. */
class RelicSurface
{
public:
	explicit RelicSurface(const RelicConfig &config);

	double zMax() const { return zMax_; }
	double maxRadius() const { return maxRadius_; }
	/* Radius of the true surface at (theta, z), 0 <= z <= zMax. */
	double radius(double thetaRad, double z) const;
	double relief(double thetaRad, double z) const; // h in mm
	Eigen::Vector3f albedo(double thetaRad, double z) const;

	/* First intersection of the ray o + t d (d unit, t in (tMin, tMax)) with the surface. */
	bool intersect(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMin, double tMax,
		       SurfaceHit &hit) const;

	/* Signed distance of p to the side surface, to first order (positive outside). */
	double sideDistance(const Eigen::Vector3d &p) const;

private:
	double smoothRadius(double z, double *slope = nullptr) const;
	double gap(const Eigen::Vector3d &p) const; // rho - radius(theta, z)
	Eigen::Vector3d sideNormal(const Eigen::Vector3d &p) const;
	double sideHit(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMin, double tMax,
		       int depth) const;
	/* First t in (tMin, tMax) where the ray meets the piecewise-conical surface r(z) + offset * s. */
	double coneHit(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMin, double tMax,
		       bool envelope) const;

	std::vector<Eigen::Vector2d> profile_;
	std::vector<double> slope_, stretch_;
	RelicConfig config_;
	double zMax_ = 0.0, maxRadius_ = 0.0, envelopeOffset_ = 0.0;
};

} // namespace relicscan::sim

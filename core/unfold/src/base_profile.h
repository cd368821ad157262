#pragma once

#include <cstddef>
#include <functional>

#include <Eigen/Core>

#include "meridian_polyline.h"

namespace relicscan::unfold
{

/* A flat base's corner with the wall (Unfolder::Impl::refineBaseCorner), in the half-plane of
 * radius and height: the base's line z = baseA + baseB r, the wall's curve
 * origin + t w + (h0 + h1 t + h2 t^2) n near the meridian, meeting at t = tCorner. */
struct BaseCorner {
	Eigen::Vector2d point = Eigen::Vector2d::Zero(), wallDir = Eigen::Vector2d::UnitY(),
			baseDir = -Eigen::Vector2d::UnitX();
	double baseA = 0.0, baseB = 0.0;
	Eigen::Vector2d origin = Eigen::Vector2d::Zero(), w = Eigen::Vector2d::UnitY(),
			n = -Eigen::Vector2d::UnitX();
	double h0 = 0.0, h1 = 0.0, h2 = 0.0, tCorner = 0.0;

	Eigen::Vector2d wallAt(double t) const
	{
		return origin + t * w + (h0 + h1 * t + h2 * t * t) * n;
	}
	double baseZ(double r) const { return baseA + baseB * r; }
};

struct BaseProfileOptions {
	double angleRad = 0.0; // the dial: the meridian's angle about the axis
	double spacingMm = 1.0; // the cloud's point spacing
};

/* Fits the corner to the cloud's points near it (Unfolder's refineBaseCorner): base0, base1 the
 * base's stretch of the profile, corner and wallDir the first estimate, in (radius, height). */
using CornerRefiner = std::function<bool(const Eigen::Vector2d &base0, const Eigen::Vector2d &base1,
    const Eigen::Vector2d &corner, const Eigen::Vector2d &wallDir, BaseCorner &out)>;

struct BaseProfile {
	size_t kBase = 0; // the profile's sample at the corner (0: no base)
	bool haveCorner = false; // the corner from the spline's base and wall lines
	bool refinedCorner = false; // ... fitted to the points (corner holds the fit)
	BaseCorner corner;
	/* The corner in (radius, height), and the directions from it up the wall and across the
	 * base to the axis. */
	Eigen::Vector2d cornerRZ = Eigen::Vector2d::Zero(),
			cornerWallDir = Eigen::Vector2d::UnitY(),
			cornerBaseDir = -Eigen::Vector2d::UnitX();
	/* The profile: the meridian as given, or through the refined corner (the base's line for 5
	 * mm before it, the wall's curve for 8 mm after it), starting on the axis. */
	MeridianPolyline profile;
};

/* The base (with the axis guide): the profile's first stretch when it starts near the axis
 * (within 35 % of the largest radius) and runs within 20 degrees of flat for more than 10 % of
 * the radius (and 3 spacings); its corner with the wall where the base's line (its first 70 %)
 * meets the wall's (2 to 6 mm past the stretch's end), refined by refine when given. */
BaseProfile findBaseProfile(
    MeridianPolyline mline, const BaseProfileOptions &options, const CornerRefiner &refine);

} // namespace relicscan::unfold

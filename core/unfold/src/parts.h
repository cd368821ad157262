#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "ends.h"
#include "projection.h"
#include "relicscan/unfold/prime_meridian.h"

namespace relicscan::unfold
{

/* What each point of the cloud is (UnfoldResult::part): 0 the wall, 1 the base, 2 an appendage, 3
 * an end inside the wall. */
struct PartsOptions {
	double angleRad = 0.0; // the dial: the base image's +x is the meridian's direction
	double spacingMm = 1.0;
	/* A base on the profile drawn apart (split along the guide; base_profile.h): its points are
	 * those whose foot on the profile (lookup) lies before the wall's start, or, with the
	 * corner known, on the base's side of the corner's bisector (a quarter spacing of margin),
	 * and below zTop. */
	bool baseOnProfile = false;
	const ProfileLookup *lookup = nullptr;
	double zTop = 0.0;
	double wallStartArc = 0.0;
	bool haveCorner = false;
	Eigen::Vector2d cornerRZ = Eigen::Vector2d::Zero(),
			cornerWallDir = Eigen::Vector2d::UnitY(),
			cornerBaseDir = -Eigen::Vector2d::UnitX();
};

struct Parts {
	std::vector<uint8_t> part; // per point
	size_t appendagePoints = 0, basePoints = 0, endPoints = 0;
	std::vector<double> endLevelsMm; // the ends of part 3
	/* The base (part 1) seen along the axis from below: +x towards the meridian (UnfoldResult).
	 */
	std::vector<uint32_t> baseIndex;
	std::vector<float> baseX, baseY;
};

/* The parts from the cloud's flags (CylindricalCloud::appendage: 1 an appendage, 2 + l the l-th
 * end of ends) and a base on the profile. The lowest end, in the lower half of the cloud's
 * height, is the base when the profile has none. relief (per point) becomes the height below the
 * base for its points (outward is down there) and the height above its end for an end's. */
Parts assignParts(const CylindricalCloud &cloud, std::span<const EndLevel> ends,
    std::span<float> relief, const PartsOptions &options);

} // namespace relicscan::unfold

#pragma once

#include <algorithm>
#include <cmath>

#include "relicscan/cloud/synthetic_sherd.h"

/* The sherds the tests and benchmarks share (cloud/synthetic_sherd.h makes them), so that each
 * test adjusts one spec instead of restating it. Header-only, no gtest, no PCL (the benchmarks use
 * it too). */
namespace relicscan::test
{

/* The jar of the issue 19 tests: 140 mm across at z = 0, 180 mm at z = 100 (its widest). */
inline double jarRadius(double z)
{
	return 70.0 + 20.0 * std::sin(z / 200.0 * M_PI);
}

/* A bowl 160 mm across at its rim (z = 80). */
inline double bowlRadius(double z)
{
	return 20.0 + 0.75 * std::sqrt(std::max(0.0, 80.0 * 80.0 - (80.0 - z) * (80.0 - z)));
}

/* The jar sherd: 80 deg x 60 mm of the jar's wall (z 60 to 120), both faces 6 mm apart
 * and its breaks, 60,000 points with exact normals, 0.02 mm noise, tilted 35 deg, turned 20 deg
 * and moved (5, 8, -3) mm. Each test changes what it needs (thickness 0: the outer face alone). */
inline cloud::SherdSpec jarWallSherd(unsigned seed = 1)
{
	cloud::SherdSpec spec;
	spec.radius = jarRadius;
	spec.z0Mm = 60;
	spec.z1Mm = 120;
	spec.arcDeg = 80;
	spec.thicknessMm = 6;
	spec.points = 60000;
	spec.noiseMm = 0.02;
	spec.seed = seed;
	spec.tiltDeg = 35;
	spec.yawDeg = 20;
	spec.offsetMm = {5, 8, -3};
	return spec;
}

} // namespace relicscan::test

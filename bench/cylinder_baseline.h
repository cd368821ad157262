#pragma once

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/unfold/raster.h"

namespace relicscan::bench {

/* The plain reference for the unfolding's speed: unroll about Z (x = R phi, R the mean radius,
 * y = z), about 2048 px across, each pixel the mean colour of its points (RGB, or BGR for
 * OpenCV), white where none. No axis, no patches, no filtering, no hole filling. */
unfold::Image cylinderUnroll(const cloud::PointCloud &cloud, bool bgr = false);

} // namespace relicscan::bench

#pragma once

#include <cstdint>
#include <memory>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"
#include "relicscan/unfold/image.h"
#include "relicscan/unfold/raster.h"
#include "relicscan/unfold/unfold.h"

namespace relicscan::unfold
{

/* The kept points of an unfolding splatted into the developed plane (renderImages' first step):
 * each point adds to its pixel and, over a footprint about its spacing, with weight 0.15 (a
 * separable box of the sums, drawn in tiles of rows on all cores); points far off the surface
 * (3 robust sigmas of the relief) weigh little where they overlap it; holes up to holeFillPx are
 * closed. The pixel size as RasterOptions gives it. */
struct SplatOptions {
	double mmPerPx = 0.0, dpi = 0.0;
	int targetWidthPx = 2048;
	int holeFillPx = 2;
	int maxSidePx = 20000;
	bool cells = true; // each pixel's cell (for sections.png and distortion.png)
	ReliefSource reliefSource = ReliefSource::Smooth;
};

struct Splat {
	Status status;
	int width = 0, height = 0;
	double mmPerPx = 0.0;
	double x0 = 0.0,
	       y0 = 0.0; // developed coordinates of the top-left pixel corner (+x right, +y up)
	ReliefSource reliefSource = ReliefSource::Smooth; // what relief holds
	bool colour = false; // the cloud has colour: colourImage holds it
	double reliefScaleMm = 0.0; // the kept points' robust sigma of the relief
	/* Per pixel, row-major: the colour where drawn (white elsewhere; white throughout when the
	 * cloud has none), the relief (0 where not drawn), nonzero where drawn or a hole closed,
	 * the cell (when asked; -1 none). */
	Image colourImage;
	std::unique_ptr<float[]> relief;
	std::unique_ptr<uint8_t[]> drawn;
	std::unique_ptr<int32_t[]> cells;
	double ms = 0.0;
};

Splat splatPoints(
    const cloud::PointCloud &cloud, const UnfoldResult &unfolding, const SplatOptions &options);

} // namespace relicscan::unfold

#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/status.h"
#include "relicscan/unfold/image.h"
#include "relicscan/unfold/png_writer.h"
#include "relicscan/unfold/unfold.h"

namespace relicscan::unfold {


/* What relief.png and relief16.png show: the relief to the smooth surface (UnfoldResult::relief,
 * no stripe of the grid), or the paper's D to the flat patches (UnfoldResult::d). */
enum class ReliefSource { Smooth, Patch };
const char *reliefSourceName(ReliefSource source);

/* sections.png draws the appendages' points (UnfoldResult::part 2: handles, lugs, spouts) where
 * they stand on the wall in this colour (RGB), which no cell of the grid has. */
inline constexpr uint8_t kAppendageColour[3] = {255, 0, 255};

struct RasterOptions {
	double mmPerPx = 0.0;     // pixel size; 0: from dpi, else about targetWidthPx across
	double dpi = 0.0;
	int targetWidthPx = 2048;
	int holeFillPx = 2;       // holes up to this size are filled; larger gaps stay empty
	int maxSidePx = 20000;
	bool relief = true, relief16 = true, sections = true, distortion = true; // unfolded always
	ReliefSource reliefSource = ReliefSource::Smooth;
	bool base = true; // base.png when the relic has a base (UnfoldResult::basePoints)
	/* Called as soon as each image is finished (name: its file name, e.g. "relief.png"), from
	 * the rendering thread; its pixels are not touched again (the result moves them, it does not
	 * copy them), so they may be encoded meanwhile. */
	std::function<void(const char *name, ImageView image, double dpi)> onImage;
};

/* thickness.png's image and figures (renderThickness). */
struct ThicknessImage {
	Image image;
	double loMm = 0.0, hiMm = 0.0; // the colour bar's ends
	double minMm = 0.0, medianMm = 0.0, maxMm = 0.0; // over the drawn pixels
	size_t pixels = 0; // drawn
};

struct RasterResult {
	Status status;
	double mmPerPx = 0.0, dpi = 0.0;
	int width = 0, height = 0;
	double x0 = 0.0, y0 = 0.0;  // developed coordinates of the top-left pixel corner (+x right, +y up)
	double relief16Zero = 32768.0, relief16MmPerUnit = 0.0; // D = (value - zero) * mm_per_unit; 0 = no data
	double reliefScaleMm = 0.0; // |D| at the ends of relief.png's colour bar
	ReliefSource reliefSource = ReliefSource::Smooth; // what relief.png and relief16.png show
	Image unfolded, relief, relief16, sections, distortion;
	/* The base seen along the axis from below (same pixel size, scale bar below), when the relic
	 * has one: colour, or its shaded relief; baseX0, baseY0: the base frame's (x, y) of the
	 * top-left pixel corner (+x right, +y down: UnfoldResult::baseX, baseY). */
	Image base;
	double baseX0 = 0.0, baseY0 = 0.0;
	/* A fragment (writeUnfoldOutputs): thickness.png on this grid, and the interior face's
	 * images (interior_*.png, at the same pixel size), when it has them. */
	ThicknessImage thickness;
	std::shared_ptr<RasterResult> interior;
	std::map<std::string, double> timingsMs;
};

/* thickness.png of a fragment with both faces: UnfoldResult::thickness of the exterior's kept
 * points on the exterior's development (its RasterResult's grid: x0, y0, mmPerPx, width,
 * height), in mm: per pixel the mean over a box of about 1.5 point spacings, drawn where it holds
 * a point, with the ramp of thicknessColour from loMm to hiMm (the 1st and 99th percentiles of
 * the pixels), a colour bar and a scale bar in a strip below. Empty without thickness. */
ThicknessImage renderThickness(const UnfoldResult &unfolding, const RasterResult &grid);

/* thickness.png's colour (RGB) at t in [0, 1] of its bar: pale yellow, orange, red, dark red. */
std::array<uint8_t, 3> thicknessColour(double t);

/* Splats the kept points of an unfolding into the developed plane and renders the images:
 * colour (shaded relief where the cloud has no colour), relief with colour and scale bars, 16-bit
 * relief, sections with the grid, the prime meridian and the appendages, and the distortion per
 * cell. */
RasterResult renderImages(const cloud::PointCloud &cloud, const UnfoldResult &unfolding,
			  const RasterOptions &options = {});

} // namespace relicscan::unfold

#pragma once

#include <filesystem>
#include <functional>

#include <nlohmann/json_fwd.hpp>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"
#include "relicscan/unfold/raster.h"
#include "relicscan/unfold/unfold.h"
#include "relicscan/unfold/unfold_outputs.h"

namespace relicscan::unfold
{

/* A fragment's own outputs beside the exterior's (writeUnfoldOutputs): thickness.png on the
 * exterior's grid, and the interior face's development (UnfoldResult::interior) as
 * interior_unfolded.png, interior_relief.png, interior_relief16.png (the exterior's pixel size)
 * and interior_developed.ply. */
struct FragmentOutputs {
	cloud::PointCloud inner; // the interior face's points and colours
	std::vector<uint32_t> index; // developed.ply's index of each (the input's)
};

/* Draws thickness.png and the interior's images into raster (thickness, interior), handing each
 * to onImage (the interior's named interior_*.png) as it is finished. */
void renderFragmentImages(const cloud::PointCloud &cloud, const UnfoldResult &result,
    const RasterOptions &options, const OutputContext &context, RasterResult &raster,
    FragmentOutputs &keep);

/* interior_developed.ply: the interior's kept points in its developed plane (as developed.ply). */
Status writeInteriorDeveloped(
    const std::filesystem::path &folder, const UnfoldResult &result, const FragmentOutputs &keep);

/* metadata.json's "fragment", "faces", "thickness" and "interior" (a fragment only). */
void addFragmentMetadata(nlohmann::json &m, const UnfoldResult &result, const RasterResult &raster);

} // namespace relicscan::unfold

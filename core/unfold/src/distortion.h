#pragma once

#include <vector>

#include "development.h"
#include "projection.h"
#include "relicscan/unfold/unfold.h"

namespace relicscan::unfold
{

/* The distortion of a development (paper 3.6) per cell: the developed length of the cell's
 * mid-lines (u = 0.5 and v = 0.5) over their length on the patch. With the paper's method the
 * developed cell is the bilinear map of its developed nodes (row lengths are kept, so its
 * distortion is the shear along the meridians); with a peer, each mid-line end is developed by
 * it. */
struct DistortionResult {
	std::vector<CellDistortion> cells; // rows x cols, row-major
	DistortionSummary summary;
};

/* patches: rows x cols (buildPatches); grid: the developed nodes (developGrid). */
DistortionResult measureDistortion(const std::vector<Patch> &patches, const GridDevelopment &grid,
    const PeerDevelopment &peers, int rows, int cols);

} // namespace relicscan::unfold

#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Core>

namespace relicscan::unfold
{

/* The separate pieces of a cloud: its points joined where they lie within a cell of each other
 * (26-connected cells of cellMm), the pieces counted by their share of the points (a stray
 * cluster is not a piece). A sherd's cloud is one piece; two sherds scanned together are two. */
struct PiecesOptions {
	double cellMm = 2.0; // the gap that separates two pieces is at least this, at most twice it
	double minShare = 0.05; // a component with fewer of the points is not a piece
	size_t samplePoints = 60000; // every k-th point, so that the grid stays small
};

struct PiecesResult {
	int pieces = 0; // components with at least minShare of the points
	std::vector<size_t> sizes; // their points (of the sample), largest first
	size_t samplePoints = 0;
};

PiecesResult findPieces(
    const std::vector<Eigen::Vector3f> &points, const PiecesOptions &options = {});

} // namespace relicscan::unfold

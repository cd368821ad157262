#pragma once

#include <vector>

#include <Eigen/Core>

namespace relicscan::sl {

/*
 * Each point's mean distance to its k nearest other points, as PCL's StatisticalOutlierRemoval
 * measures it (the k + 1 nearest with the point itself first, sorted by distance; the square
 * roots of the last k summed in that order), found exactly on a grid of cubic cells instead of a
 * k-d tree: a cell's points take the 3 x 3 x 3 cells around it as candidates, and a point whose
 * k + 1-th nearest candidate is nearer than that block's faces is settled there; the others (1.8 %
 * on a view of the built-in jar) are searched ring by ring until no unvisited cell can hold a
 * nearer point. The squared distances are summed as FLANN's L2_Simple sums them, so the figures are
 * a k-d tree's to the last bit. On one voxel-downsampled view of the built-in jar (150,350 points)
 * this took 250 ms against PCL's KdTreeFLANN searches' 635 ms on one core (BM_ViewOutliers/1); it
 * stands in for them in removeOutliers.
 */
struct NeighbourDistanceOptions {
	int k = 16;
	double cellMm = 0.0; // the grid's cell; 0: from the cloud's extent and size
};

struct NeighbourDistanceResult {
	std::vector<float> meanDistance; // one per point; 0 where the cloud has k points or fewer
	double cellMm = 0.0;             // the cell used
};

NeighbourDistanceResult meanNeighbourDistances(const std::vector<Eigen::Vector3f> &points,
					       const NeighbourDistanceOptions &options = {});

} // namespace relicscan::sl

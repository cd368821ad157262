#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace relicscan::cloud {

using Rgb = std::array<uint8_t, 3>;

/* A point cloud in millimetres, free of PCL types so that it can be included anywhere.
 * colors, normals and colorWeights are either empty or as long as points. colorWeights: how much
 * each point's colour counts where colours are averaged (sl::VoxelMerger; a merged voxel's is the
 * sum of its points'); empty: every colour counts the same. */
struct PointCloud {
	std::vector<Eigen::Vector3f> points;
	std::vector<Rgb> colors;
	std::vector<Eigen::Vector3f> normals;
	std::vector<float> colorWeights;

	size_t size() const { return points.size(); }
	bool empty() const { return points.empty(); }
	bool hasColors() const { return !colors.empty() && colors.size() == points.size(); }
	bool hasNormals() const { return !normals.empty() && normals.size() == points.size(); }
	bool hasColorWeights() const { return hasColors() && colorWeights.size() == points.size(); }
};

} // namespace relicscan::cloud

#pragma once

#include <array>
#include <string_view>
#include <vector>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"

namespace relicscan::cloud {

struct PlyContents {
	size_t vertexCount = 0;
	std::vector<Eigen::Vector3f> points;
	std::vector<Rgb> colors;
	std::vector<Eigen::Vector3f> normals;
	/* The faces' triangles (polygons fanned from their first corner), when the file has a face
	 * element with vertex_indices (or vertex_index) after its vertices. */
	std::vector<std::array<uint32_t, 3>> triangles;
};

/* Parses a whole PLY file held in memory. */
Status readPly(std::string_view data, PlyContents &out);

} // namespace relicscan::cloud

#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"

namespace relicscan::cloud {

/* A triangle mesh (a photogrammetry export): vertices, optional per-vertex colours, triangles. */
struct Mesh {
	std::vector<Eigen::Vector3f> vertices;
	std::vector<Rgb> colors; // empty or one per vertex
	std::vector<std::array<uint32_t, 3>> triangles;
};

struct MeshSampleOptions {
	/* Samples per mm^2 of surface; 0: the default, about 300,000 samples over the mesh (at
	 * least 20 per vertex, at most 400 per mm^2: 0.05 mm apart). */
	double densityPerMm2 = 0.0;
	unsigned seed = 1;
};

struct MeshSampleResult {
	Status status;
	PointCloud cloud;           // the samples, with colours interpolated when the mesh has them
	std::vector<uint32_t> face; // per sample, its triangle
	double areaMm2 = 0.0;
	double densityPerMm2 = 0.0; // used
};

/* Samples a mesh uniformly by area: each triangle takes its share (area x density: the whole
 * part, and one more with the probability of the fraction), each sample uniform on it
 * (barycentric square-root rule), its colour interpolated from the corners. Degenerate
 * triangles take none. */
MeshSampleResult sampleMeshSurface(const Mesh &mesh, const MeshSampleOptions &options = {});

} // namespace relicscan::cloud

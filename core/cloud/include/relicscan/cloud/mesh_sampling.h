#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"

namespace relicscan::cloud
{

/* A triangle mesh (a photogrammetry export): vertices, optional per-vertex colours, triangles,
 * optional per-vertex normals. */
struct Mesh {
	std::vector<Eigen::Vector3f> vertices;
	std::vector<Rgb> colors; // empty or one per vertex
	std::vector<std::array<uint32_t, 3>> triangles;
	std::vector<Eigen::Vector3f> normals; // empty or one per vertex
};

/* The default sampling: as many samples as the mesh has vertices (its own resolution), at least
 * kMeshSamplesAtLeast and at most kMeshSamplesAtMost, never closer than kMeshSpacingAtLeastMm. */
constexpr size_t kMeshSamplesAtLeast = 300000;
constexpr size_t kMeshSamplesAtMost = 2000000;
constexpr double kMeshSpacingAtLeastMm = 0.05;

/* The default density (samples per mm^2) of a mesh of this area and this many vertices: one over
 * the square of the spacing sqrt(area / samples), samples = the vertices bounded as above. */
double defaultMeshDensity(double areaMm2, size_t vertices);

struct MeshSampleOptions {
	/* Samples per mm^2 of surface; 0: defaultMeshDensity. */
	double densityPerMm2 = 0.0;
	unsigned seed = 1;
};

struct MeshSampleResult {
	Status status;
	/* The samples, with colours interpolated when the mesh has them, and normals: the mesh's
	 * vertex normals interpolated (normalised) when it has them, else the faces' normals; all
	 * turned over when they face inwards on the whole (normalsFlipped). */
	PointCloud cloud;
	std::vector<uint32_t> face; // per sample, its triangle
	double areaMm2 = 0.0;
	double densityPerMm2 = 0.0; // used
	bool normalsFlipped = false;
};

/* Samples a mesh uniformly by area: each triangle takes its share (area x density: the whole
 * part, and one more with the probability of the fraction), each sample uniform on it
 * (barycentric square-root rule), its colour and normal interpolated from the corners. Degenerate
 * triangles take none. The normals face outwards: the faces' winding (or the vertex normals) is
 * turned over when the area-weighted sum of n . (c - centroid) over the faces (c a face's centre;
 * three times the volume for a closed mesh facing out) is negative. */
MeshSampleResult sampleMeshSurface(const Mesh &mesh, const MeshSampleOptions &options = {});

} // namespace relicscan::cloud

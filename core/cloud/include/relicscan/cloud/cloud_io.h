#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/status.h"

namespace relicscan::cloud {

enum class CloudFormat { Unknown, Ply, Pcd, Xyz, Obj };

/* By extension (.ply, .pcd, .xyz, .txt, .obj), then by the first bytes ("ply", "# .PCD"). */
CloudFormat detectCloudFormat(const std::filesystem::path &path);

struct ReadCloudResult {
	Status status;
	PointCloud cloud;
	/* For each kept point, its 0-based index among the file's vertices. */
	std::vector<uint32_t> sourceIndex;
	size_t pointsInFile = 0;
	size_t droppedNonFinite = 0; // NaN or Inf coordinates, dropped
	std::string format;          // "ply-binary-le", "ply-ascii", "pcd", "xyz", "obj", ...
	/* A mesh (PLY or OBJ with faces) read with ReadCloudOptions::sampleMeshes: the cloud holds
	 * samples of its faces, and sourceIndex numbers the samples (it is the identity). */
	bool meshSampled = false;
	size_t meshVertices = 0, meshTriangles = 0;
	double meshAreaMm2 = 0.0, meshDensityPerMm2 = 0.0;
	/* The samples' normals: the vertex normals interpolated (else the faces'), turned over when
	 * the mesh faced inwards on the whole (mesh_sampling.h). */
	bool meshVertexNormals = false, meshNormalsFlipped = false;
	double meshAcrossMm = 0.0; // the vertices' size across (units.h: cloudAcrossMm)
};

struct ReadCloudOptions {
	/* A file with faces is sampled uniformly by area on them (mesh_sampling.h) instead of being
	 * read as its vertices. */
	bool sampleMeshes = false;
	double meshDensityPerMm2 = 0.0; // 0: the default of MeshSampleOptions
	/* Millimetres per unit of the file (units.h: millimetresPer): the points are scaled by it
	 * (scaleCloud) as soon as they are read, before a mesh is sampled. */
	double millimetresPerUnit = 1.0;
};

/* Reads PLY (ascii, binary little and big endian; a mesh is read as its vertices), PCD,
 * XYZ/TXT ("x y z [r g b [nx ny nz]]") and OBJ (tinyobjloader; vertices, and vertex colours and
 * normals when every vertex has one). Colour and normals are read when present. */
ReadCloudResult readCloud(const std::filesystem::path &path);

/* The same, a mesh sampled on its faces when options.sampleMeshes. */
ReadCloudResult readCloud(const std::filesystem::path &path, const ReadCloudOptions &options);

/* One extra per-vertex property of a PLY file being written. */
struct PlyFloatProperty {
	std::string name;
	const std::vector<float> *values;
};

/* Writes a binary little-endian PLY atomically: float x y z, the extra float properties,
 * uint index when given, uchar red green blue when cloud has colours, float nx ny nz when it has
 * normals. */
Status writePly(const std::filesystem::path &path, const PointCloud &cloud,
		const std::vector<PlyFloatProperty> &extra = {},
		const std::vector<uint32_t> *index = nullptr);

/* One column of a PLY vertex element being written: a name, a type of 1 byte (uchar) or 4 bytes
 * (float or uint), and where the values of vertex k are: data + k * stride. */
struct PlyColumn {
	enum class Type { Float, UInt, UChar };
	std::string name;
	Type type;
	const void *data;
	size_t stride;
};

/* Appends uchar red, green, blue columns over colours. */
void addColourColumns(std::vector<PlyColumn> &columns, const std::vector<Rgb> &colours);

/* Writes a binary little-endian PLY atomically from columns, streamed to the file: vertices k in
 * [0, n) with keep == nullptr or keep[k] != 0, in order. */
Status writePlyColumns(const std::filesystem::path &path, size_t n, const std::vector<PlyColumn> &columns,
		       const uint8_t *keep = nullptr, FileSync sync = FileSync::Now);

} // namespace relicscan::cloud

#include "relicscan/cloud/mesh_sampling.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/Geometry>

namespace relicscan::cloud
{

double defaultMeshDensity(double areaMm2, size_t vertices)
{
	if (!(areaMm2 > 0.0))
		return 0.0;
	const size_t samples = std::clamp(vertices, kMeshSamplesAtLeast, kMeshSamplesAtMost);
	const double spacing
	    = std::max(std::sqrt(areaMm2 / static_cast<double>(samples)), kMeshSpacingAtLeastMm);
	return 1.0 / (spacing * spacing);
}

namespace
{

/* Each triangle's area, and whether the faces (or the vertex normals) face inwards on the whole. */
Status measureFaces(const Mesh &mesh, std::vector<double> &area, double &total, bool &inwards)
{
	const size_t nv = mesh.vertices.size();
	const bool vertexNormals = mesh.normals.size() == nv;
	area.assign(mesh.triangles.size(), 0.0);
	total = 0.0;
	Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
	for (const auto &v : mesh.vertices)
		centroid += v.cast<double>();
	centroid /= std::max<size_t>(nv, 1);
	double outward = 0.0; // sum over faces of area x n . (centre - centroid)
	for (size_t t = 0; t < mesh.triangles.size(); t++) {
		const auto &tri = mesh.triangles[t];
		if (tri[0] >= nv || tri[1] >= nv || tri[2] >= nv)
			return {StatusCode::BadInput,
			    "mesh face " + std::to_string(t)
				+ " refers to a vertex that does not exist"};
		const Eigen::Vector3d a = mesh.vertices[tri[0]].cast<double>(),
				      b = mesh.vertices[tri[1]].cast<double>(),
				      c = mesh.vertices[tri[2]].cast<double>();
		const Eigen::Vector3d cross = (b - a).cross(c - a);
		const double s = 0.5 * cross.norm();
		if (!std::isfinite(s))
			continue;
		area[t] = s;
		total += s;
		Eigen::Vector3d n = cross; // |n| = 2 area
		if (vertexNormals) {
			const Eigen::Vector3d m
			    = (mesh.normals[tri[0]] + mesh.normals[tri[1]] + mesh.normals[tri[2]])
				  .cast<double>();
			n = m.allFinite() && m.norm() > 0 ? (m.normalized() * 2.0 * s).eval()
							  : Eigen::Vector3d::Zero();
		}
		outward += 0.5 * n.dot((a + b + c) / 3.0 - centroid);
	}
	inwards = outward < 0.0;
	return {};
}

} // namespace

MeshSampleResult sampleMeshSurface(const Mesh &mesh, const MeshSampleOptions &options)
{
	MeshSampleResult result;
	if (mesh.triangles.empty()) {
		result.status = {StatusCode::BadInput, "the mesh has no faces to sample"};
		return result;
	}
	const size_t nv = mesh.vertices.size();
	std::vector<double> area;
	double total = 0.0;
	bool inwards = false;
	if (Status s = measureFaces(mesh, area, total, inwards); !s.ok()) {
		result.status = s;
		return result;
	}
	if (!(total > 0.0)) {
		result.status = {StatusCode::BadInput, "the mesh's faces have no area"};
		return result;
	}
	double density = options.densityPerMm2;
	if (!(density > 0.0))
		density = defaultMeshDensity(total, nv);
	result.areaMm2 = total;
	result.densityPerMm2 = density;
	result.normalsFlipped = inwards;
	const bool colour = mesh.colors.size() == nv, vertexNormals = mesh.normals.size() == nv;
	const float facing = inwards ? -1.0f : 1.0f;
	std::mt19937_64 rng(options.seed);
	std::uniform_real_distribution<double> uni(0.0, 1.0);
	const size_t expected = static_cast<size_t>(total * density * 1.01) + 16;
	PointCloud &cloud = result.cloud;
	cloud.points.reserve(expected);
	cloud.normals.reserve(expected);
	result.face.reserve(expected);
	if (colour)
		cloud.colors.reserve(expected);
	for (size_t t = 0; t < mesh.triangles.size(); t++) {
		const double want = area[t] * density;
		size_t count = static_cast<size_t>(want);
		if (uni(rng) < want - static_cast<double>(count))
			count++;
		if (count == 0)
			continue;
		const auto &tri = mesh.triangles[t];
		const Eigen::Vector3d a = mesh.vertices[tri[0]].cast<double>(),
				      b = mesh.vertices[tri[1]].cast<double>(),
				      c = mesh.vertices[tri[2]].cast<double>();
		const Eigen::Vector3f faceNormal
		    = ((b - a).cross(c - a).normalized() * facing).cast<float>();
		for (size_t k = 0; k < count; k++) {
			const double r1 = std::sqrt(uni(rng)), r2 = uni(rng);
			const double wa = 1.0 - r1, wb = r1 * (1.0 - r2), wc = r1 * r2;
			cloud.points.push_back((wa * a + wb * b + wc * c).cast<float>());
			result.face.push_back(static_cast<uint32_t>(t));
			Eigen::Vector3f n = faceNormal;
			if (vertexNormals) {
				const Eigen::Vector3f m
				    = static_cast<float>(wa) * mesh.normals[tri[0]]
				    + static_cast<float>(wb) * mesh.normals[tri[1]]
				    + static_cast<float>(wc) * mesh.normals[tri[2]];
				const float len = m.norm();
				if (len > 1e-12f && std::isfinite(len))
					n = m * (facing / len);
			}
			cloud.normals.push_back(n);
			if (colour) {
				Rgb rgb;
				for (int ch = 0; ch < 3; ch++)
					rgb[ch] = static_cast<uint8_t>(
					    std::clamp(std::lround(wa * mesh.colors[tri[0]][ch]
							   + wb * mesh.colors[tri[1]][ch]
							   + wc * mesh.colors[tri[2]][ch]),
						0L, 255L));
				cloud.colors.push_back(rgb);
			}
		}
	}
	return result;
}

} // namespace relicscan::cloud

#include "relicscan/cloud/mesh_sampling.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/Geometry>

namespace relicscan::cloud {

MeshSampleResult sampleMeshSurface(const Mesh &mesh, const MeshSampleOptions &options)
{
	MeshSampleResult result;
	if (mesh.triangles.empty()) {
		result.status = {StatusCode::BadInput, "the mesh has no faces to sample"};
		return result;
	}
	const size_t nv = mesh.vertices.size();
	std::vector<double> area(mesh.triangles.size(), 0.0);
	double total = 0.0;
	for (size_t t = 0; t < mesh.triangles.size(); t++) {
		const auto &tri = mesh.triangles[t];
		if (tri[0] >= nv || tri[1] >= nv || tri[2] >= nv) {
			result.status = {StatusCode::BadInput, "mesh face " + std::to_string(t) +
								       " refers to a vertex that does not exist"};
			return result;
		}
		const Eigen::Vector3d a = mesh.vertices[tri[0]].cast<double>(), b = mesh.vertices[tri[1]].cast<double>(),
				      c = mesh.vertices[tri[2]].cast<double>();
		const double s = 0.5 * (b - a).cross(c - a).norm();
		area[t] = std::isfinite(s) ? s : 0.0;
		total += area[t];
	}
	if (!(total > 0.0)) {
		result.status = {StatusCode::BadInput, "the mesh's faces have no area"};
		return result;
	}
	double density = options.densityPerMm2;
	if (!(density > 0.0))
		density = std::min(std::max(300000.0, 20.0 * nv) / total, 400.0);
	result.areaMm2 = total;
	result.densityPerMm2 = density;
	const bool colour = mesh.colors.size() == nv;
	std::mt19937_64 rng(options.seed);
	std::uniform_real_distribution<double> uni(0.0, 1.0);
	const size_t expected = static_cast<size_t>(total * density * 1.01) + 16;
	result.cloud.points.reserve(expected);
	result.face.reserve(expected);
	if (colour)
		result.cloud.colors.reserve(expected);
	for (size_t t = 0; t < mesh.triangles.size(); t++) {
		const double want = area[t] * density;
		size_t count = static_cast<size_t>(want);
		if (uni(rng) < want - static_cast<double>(count))
			count++;
		if (count == 0)
			continue;
		const auto &tri = mesh.triangles[t];
		const Eigen::Vector3d a = mesh.vertices[tri[0]].cast<double>(), b = mesh.vertices[tri[1]].cast<double>(),
				      c = mesh.vertices[tri[2]].cast<double>();
		for (size_t k = 0; k < count; k++) {
			const double r1 = std::sqrt(uni(rng)), r2 = uni(rng);
			const double wa = 1.0 - r1, wb = r1 * (1.0 - r2), wc = r1 * r2;
			result.cloud.points.push_back((wa * a + wb * b + wc * c).cast<float>());
			result.face.push_back(static_cast<uint32_t>(t));
			if (colour) {
				Rgb rgb;
				for (int ch = 0; ch < 3; ch++)
					rgb[ch] = static_cast<uint8_t>(std::clamp(
						std::lround(wa * mesh.colors[tri[0]][ch] + wb * mesh.colors[tri[1]][ch] +
							    wc * mesh.colors[tri[2]][ch]),
						0L, 255L));
				result.cloud.colors.push_back(rgb);
			}
		}
	}
	return result;
}

} // namespace relicscan::cloud

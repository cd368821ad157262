#include <cstring>
#include <string>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/common/atomic_dir.h"

namespace relicscan::cloud {

Status writePly(const std::filesystem::path &path, const PointCloud &cloud,
		const std::vector<PlyFloatProperty> &extra, const std::vector<uint32_t> *index)
{
	const size_t n = cloud.size();
	for (const auto &e : extra)
		if (!e.values || e.values->size() != n)
			return {StatusCode::Internal, "PLY property '" + e.name + "' has the wrong size"};
	if (index && index->size() != n)
		return {StatusCode::Internal, "PLY index has the wrong size"};
	const bool color = cloud.hasColors(), normal = cloud.hasNormals();

	std::string header = "ply\nformat binary_little_endian 1.0\ncomment relicscan, units mm\n";
	header += "element vertex " + std::to_string(n) + "\n";
	header += "property float x\nproperty float y\nproperty float z\n";
	for (const auto &e : extra)
		header += "property float " + e.name + "\n";
	if (index)
		header += "property uint index\n";
	if (color)
		header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
	if (normal)
		header += "property float nx\nproperty float ny\nproperty float nz\n";
	header += "end_header\n";

	const size_t stride = 12 + 4 * extra.size() + (index ? 4 : 0) + (color ? 3 : 0) + (normal ? 12 : 0);
	std::string data;
	data.resize(header.size() + stride * n);
	std::memcpy(data.data(), header.data(), header.size());
	char *p = data.data() + header.size();
	for (size_t i = 0; i < n; i++) {
		std::memcpy(p, cloud.points[i].data(), 12);
		p += 12;
		for (const auto &e : extra) {
			std::memcpy(p, &(*e.values)[i], 4);
			p += 4;
		}
		if (index) {
			std::memcpy(p, &(*index)[i], 4);
			p += 4;
		}
		if (color) {
			std::memcpy(p, cloud.colors[i].data(), 3);
			p += 3;
		}
		if (normal) {
			std::memcpy(p, cloud.normals[i].data(), 12);
			p += 12;
		}
	}
	return writeFileAtomic(path, data);
}

} // namespace relicscan::cloud

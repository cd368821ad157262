#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/common/atomic_dir.h"

namespace relicscan::cloud {

Status writePlyColumns(const std::filesystem::path &path, size_t n, const std::vector<PlyColumn> &columns,
		       const uint8_t *keep, FileSync sync)
{
	size_t count = n;
	if (keep) {
		count = 0;
		for (size_t k = 0; k < n; k++)
			count += keep[k] != 0;
	}
	std::string header = "ply\nformat binary_little_endian 1.0\ncomment relicscan, units mm\n";
	header += "element vertex " + std::to_string(count) + "\n";
	size_t stride = 0;
	for (const auto &c : columns) {
		header += c.type == PlyColumn::Type::Float  ? "property float "
			  : c.type == PlyColumn::Type::UInt ? "property uint "
							    : "property uchar ";
		header += c.name + "\n";
		stride += c.type == PlyColumn::Type::UChar ? 1 : 4;
	}
	header += "end_header\n";

	AtomicFile file;
	if (Status s = file.open(path); !s.ok())
		return s;
	(void)file.write(header.data(), header.size());
	/* Vertices in blocks of about 256 KiB (they stay in the cache while they are filled): first
	 * a block's rows (the kept indices), then column by column into them, each column's
	 * source, stride and offset in locals (one loop over all columns per vertex reloaded them at
	 * every byte stored, which may alias them). Four or more blocks make a write of at least 1
	 * MiB, which AtomicFile passes straight to the file (smaller ones it copies into its buffer). */
	constexpr size_t kBlockBytes = size_t(256) << 10, kDirectWriteBytes = size_t(1) << 20;
	const size_t blockRows = std::max<size_t>(1, kBlockBytes / std::max<size_t>(stride, 1));
	const size_t blockBytes = blockRows * stride;
	const size_t writeRows = blockRows * (blockBytes ? (kDirectWriteBytes + blockBytes - 1) / blockBytes : 1);
	std::vector<char> chunk(writeRows * stride);
	std::vector<size_t> rows(blockRows);
	size_t k = 0;
	while (k < n) {
		size_t filled = 0;
		while (k < n && filled < writeRows) {
			size_t got = 0;
			for (; k < n && got < blockRows; k++) {
				rows[got] = k;
				got += keep ? keep[k] != 0 : 1;
			}
			const size_t *const row = rows.data();
			char *const block = chunk.data() + filled * stride;
			size_t offset = 0;
			for (const auto &c : columns) {
				const char *const src = static_cast<const char *>(c.data);
				const size_t from = c.stride;
				char *const dst = block + offset;
				if (c.type == PlyColumn::Type::UChar) {
					for (size_t r = 0; r < got; r++)
						dst[r * stride] = src[row[r] * from];
					offset += 1;
				} else {
					for (size_t r = 0; r < got; r++)
						std::memcpy(dst + r * stride, src + row[r] * from, 4);
					offset += 4;
				}
			}
			filled += got;
		}
		if (Status s = file.write(chunk.data(), filled * stride); !s.ok())
			return s;
	}
	return file.commit(sync);
}

void addColourColumns(std::vector<PlyColumn> &columns, const std::vector<Rgb> &colours)
{
	const char *c = reinterpret_cast<const char *>(colours.data());
	columns.push_back({"red", PlyColumn::Type::UChar, c, sizeof(Rgb)});
	columns.push_back({"green", PlyColumn::Type::UChar, c + 1, sizeof(Rgb)});
	columns.push_back({"blue", PlyColumn::Type::UChar, c + 2, sizeof(Rgb)});
}

Status writePly(const std::filesystem::path &path, const PointCloud &cloud,
		const std::vector<PlyFloatProperty> &extra, const std::vector<uint32_t> *index)
{
	const size_t n = cloud.size();
	for (const auto &e : extra)
		if (!e.values || e.values->size() != n)
			return {StatusCode::Internal, "PLY property '" + e.name + "' has the wrong size"};
	if (index && index->size() != n)
		return {StatusCode::Internal, "PLY index has the wrong size"};
	using T = PlyColumn::Type;
	std::vector<PlyColumn> columns;
	const char *pts = reinterpret_cast<const char *>(cloud.points.data());
	const size_t ps = sizeof(cloud.points[0]);
	columns.push_back({"x", T::Float, pts, ps});
	columns.push_back({"y", T::Float, pts + 4, ps});
	columns.push_back({"z", T::Float, pts + 8, ps});
	for (const auto &e : extra)
		columns.push_back({e.name, T::Float, e.values->data(), 4});
	if (index)
		columns.push_back({"index", T::UInt, index->data(), 4});
	if (cloud.hasColors())
		addColourColumns(columns, cloud.colors);
	if (cloud.hasNormals()) {
		const char *c = reinterpret_cast<const char *>(cloud.normals.data());
		const size_t cs = sizeof(cloud.normals[0]);
		columns.push_back({"nx", T::Float, c, cs});
		columns.push_back({"ny", T::Float, c + 4, cs});
		columns.push_back({"nz", T::Float, c + 8, cs});
	}
	return writePlyColumns(path, n, columns);
}

} // namespace relicscan::cloud

#include "relicscan/unfold/pieces.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <unordered_map>

namespace relicscan::unfold
{

namespace
{

/* Union-find with path halving. */
struct Forest {
	std::vector<uint32_t> parent;
	explicit Forest(size_t n)
	    : parent(n)
	{
		std::iota(parent.begin(), parent.end(), 0u);
	}
	uint32_t find(uint32_t a)
	{
		while (parent[a] != a) {
			parent[a] = parent[parent[a]];
			a = parent[a];
		}
		return a;
	}
	void join(uint32_t a, uint32_t b)
	{
		a = find(a);
		b = find(b);
		if (a != b)
			parent[std::max(a, b)] = std::min(a, b);
	}
};

inline uint64_t cellKey(int64_t x, int64_t y, int64_t z)
{
	/* 21 bits a coordinate (cells of 1 mm reach 1 km). */
	return (static_cast<uint64_t>(x & 0x1fffff) << 42)
	    | (static_cast<uint64_t>(y & 0x1fffff) << 21) | static_cast<uint64_t>(z & 0x1fffff);
}

} // namespace

PiecesResult findPieces(const std::vector<Eigen::Vector3f> &points, const PiecesOptions &options)
{
	PiecesResult result;
	if (points.empty() || !(options.cellMm > 0.0))
		return result;
	const size_t stride
	    = std::max<size_t>(1, points.size() / std::max<size_t>(options.samplePoints, 1));
	std::unordered_map<uint64_t, uint32_t> cells;
	std::vector<Eigen::Vector3i> coords;
	std::vector<size_t> count;
	for (size_t i = 0; i < points.size(); i += stride) {
		if (!points[i].allFinite())
			continue;
		const Eigen::Vector3i c = (points[i].cast<double>() / options.cellMm)
					      .array()
					      .floor()
					      .cast<int>()
					      .matrix();
		const auto [it, added] = cells.emplace(
		    cellKey(c.x(), c.y(), c.z()), static_cast<uint32_t>(coords.size()));
		if (added) {
			coords.push_back(c);
			count.push_back(0);
		}
		count[it->second]++;
		result.samplePoints++;
	}
	Forest forest(coords.size());
	for (size_t k = 0; k < coords.size(); k++)
		for (int dz = -1; dz <= 1; dz++)
			for (int dy = -1; dy <= 1; dy++)
				for (int dx = -1; dx <= 1; dx++) {
					const Eigen::Vector3i c
					    = coords[k] + Eigen::Vector3i(dx, dy, dz);
					const auto it = cells.find(cellKey(c.x(), c.y(), c.z()));
					if (it != cells.end())
						forest.join(static_cast<uint32_t>(k), it->second);
				}
	std::unordered_map<uint32_t, size_t> sizes;
	for (size_t k = 0; k < coords.size(); k++)
		sizes[forest.find(static_cast<uint32_t>(k))] += count[k];
	for (const auto &[root, n] : sizes)
		if (static_cast<double>(n)
		    >= options.minShare * static_cast<double>(result.samplePoints))
			result.sizes.push_back(n);
	std::sort(result.sizes.rbegin(), result.sizes.rend());
	result.pieces = static_cast<int>(result.sizes.size());
	return result;
}

} // namespace relicscan::unfold

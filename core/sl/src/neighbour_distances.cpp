#include "relicscan/sl/neighbour_distances.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include <opencv2/core/utility.hpp>

namespace relicscan::sl {

namespace {

constexpr int kBits = 21; // per axis in a cell key
constexpr int64_t kMaxCell = (int64_t(1) << kBits) - 2;

uint64_t cellKey(int64_t x, int64_t y, int64_t z)
{
	return (uint64_t(x) << (2 * kBits)) | (uint64_t(y) << kBits) | uint64_t(z);
}

/* FLANN's L2_Simple<float> on three floats: the squares summed in order, in float. */
inline float squaredDistance(const Eigen::Vector3f &a, const Eigen::Vector3f &b)
{
	float r = 0.0f;
	float d = a.x() - b.x();
	r += d * d;
	d = a.y() - b.y();
	r += d * d;
	d = a.z() - b.z();
	r += d * d;
	return r;
}

/* The grid's cell: as asked, else about k + 1 points a cell if they filled the box (on a surface
 * fewer, which costs a ring more but never a wrong neighbour); at least what the keys hold. */
double cellSize(const Eigen::Vector3d &extent, size_t n, int k, double cellMm)
{
	double h = cellMm;
	if (!(h > 0.0)) {
		const double volume = std::max(extent.x(), 1e-3) * std::max(extent.y(), 1e-3) * std::max(extent.z(), 1e-3);
		h = std::cbrt(volume * (k + 1) / static_cast<double>(n));
	}
	return std::max({h, extent.maxCoeff() / double(kMaxCell), 1e-6});
}

/* The points sorted by cell, each cell's range in the sorted order, and the searches on them. */
struct CellGrid {
	const std::vector<Eigen::Vector3f> &points;
	const int k;
	const Eigen::Vector3f lo;
	const double h, inv;
	std::vector<int64_t> cx, cy, cz;
	std::vector<std::pair<uint64_t, uint32_t>> order;
	std::vector<Eigen::Vector3f> sorted;
	int64_t maxX = 0, maxY = 0, maxZ = 0, maxRing = 0;
	std::vector<uint32_t> runs; // the first sorted index of each cell in key order, then n

	CellGrid(const std::vector<Eigen::Vector3f> &points_, int k_, const Eigen::Vector3f &lo_, double h_)
		: points(points_), k(k_), lo(lo_), h(h_), inv(1.0 / h_)
	{
		const size_t n = points.size();
		cx.resize(n);
		cy.resize(n);
		cz.resize(n);
		order.resize(n);
		for (size_t i = 0; i < n; ++i) {
			cx[i] = static_cast<int64_t>((double(points[i].x()) - lo.x()) * inv);
			cy[i] = static_cast<int64_t>((double(points[i].y()) - lo.y()) * inv);
			cz[i] = static_cast<int64_t>((double(points[i].z()) - lo.z()) * inv);
			order[i] = {cellKey(cx[i], cy[i], cz[i]), static_cast<uint32_t>(i)};
		}
		std::sort(order.begin(), order.end());
		sorted.resize(n);
		for (size_t j = 0; j < n; ++j)
			sorted[j] = points[order[j].second];
		maxX = *std::max_element(cx.begin(), cx.end());
		maxY = *std::max_element(cy.begin(), cy.end());
		maxZ = *std::max_element(cz.begin(), cz.end());
		maxRing = std::max({maxX, maxY, maxZ}) + 1;
		for (size_t j = 0; j < n; ++j)
			if (j == 0 || order[j].first != order[j - 1].first)
				runs.push_back(static_cast<uint32_t>(j));
		runs.push_back(static_cast<uint32_t>(n));
	}

	/* The first sorted point whose key is not below `key`: a cell's points are
	 * [lowerBound(key), lowerBound(key + 1)), and z being the key's lowest field, a column of
	 * cells along z is one run too. */
	uint32_t lowerBound(uint64_t key) const
	{
		return static_cast<uint32_t>(std::lower_bound(order.begin(), order.end(), key,
							       [](const std::pair<uint64_t, uint32_t> &e, uint64_t v) { return e.first < v; }) -
					     order.begin());
	}

	/* The exact search for one point: the cells around it ring by ring until no unvisited cell
	 * can hold a nearer point than the k + 1-th found. Only for the points the block search does
	 * not settle. */
	void ringSearch(uint32_t i, std::vector<float> &best) const
	{
		const Eigen::Vector3f &q = points[i];
		const int64_t qx = cx[i], qy = cy[i], qz = cz[i];
		/* The query's offsets in its cell, for each cell's nearest possible distance. */
		const double fx = (double(q.x()) - lo.x()) * inv - double(qx), fy = (double(q.y()) - lo.y()) * inv - double(qy),
			     fz = (double(q.z()) - lo.z()) * inv - double(qz);
		best.resize(static_cast<size_t>(k) + 1); // a max-heap of the k + 1 nearest
		size_t count = 0;
		auto visit = [&](int64_t x, int64_t y, int64_t z) {
			if (x < 0 || y < 0 || z < 0 || x > maxX || y > maxY || z > maxZ)
				return;
			if (count == best.size()) {
				/* Skip a cell that cannot hold a nearer point than the k + 1-th. */
				auto gap = [](int64_t c, int64_t qc, double f) {
					return c > qc ? double(c - qc) - f : c < qc ? f - double(c - qc) - 1.0 : 0.0;
				};
				const double gx = gap(x, qx, fx), gy = gap(y, qy, fy), gz = gap(z, qz, fz);
				if ((gx * gx + gy * gy + gz * gz) * h * h > double(best.front()) * (1.0 + 1e-6))
					return;
			}
			const uint64_t key = cellKey(x, y, z);
			const uint32_t from = lowerBound(key), to = lowerBound(key + 1);
			for (uint32_t j = from; j < to; ++j) {
				const float d = squaredDistance(q, sorted[j]);
				if (count < best.size()) {
					best[count++] = d;
					std::push_heap(best.begin(), best.begin() + static_cast<std::ptrdiff_t>(count));
				} else if (d < best.front()) {
					std::pop_heap(best.begin(), best.end());
					best.back() = d;
					std::push_heap(best.begin(), best.end());
				}
			}
		};
		for (int64_t ring = 0; ring <= maxRing; ++ring) {
			for (int64_t dx = -ring; dx <= ring; ++dx)
				for (int64_t dy = -ring; dy <= ring; ++dy) {
					const bool edge = dx == -ring || dx == ring || dy == -ring || dy == ring;
					if (edge) {
						for (int64_t dz = -ring; dz <= ring; ++dz)
							visit(qx + dx, qy + dy, qz + dz);
					} else {
						visit(qx + dx, qy + dy, qz - ring);
						if (ring > 0)
							visit(qx + dx, qy + dy, qz + ring);
					}
				}
			/* Every point beyond this ring is at least `ring` cells away. */
			if (count == best.size() && double(best.front()) <= double(ring) * double(ring) * h * h)
				break;
		}
		best.resize(count);
	}

	/* Cell c's points: the points of the 3 x 3 x 3 cells around it are the candidates of each
	 * (z is the key's lowest field, so each (x, y) column of three cells is one run of the sorted
	 * points: nine ranges). A point whose k + 1-th nearest candidate is nearer than the block's
	 * nearest face holds its k + 1 nearest in the block; the others take the ring search. d and
	 * best are buffers. */
	void cellMeans(int c, std::vector<float> &d, std::vector<float> &best, float *meanDistance) const
	{
		std::pair<uint32_t, uint32_t> span[9];
		const uint32_t b = runs[static_cast<size_t>(c)], e = runs[static_cast<size_t>(c) + 1];
		const uint32_t first = order[b].second;
		const int64_t x = cx[first], y = cy[first], z = cz[first];
		int spans = 0;
		for (int64_t dx = -1; dx <= 1; ++dx)
			for (int64_t dy = -1; dy <= 1; ++dy) {
				if (x + dx < 0 || y + dy < 0 || x + dx > maxX || y + dy > maxY)
					continue;
				const uint32_t from = lowerBound(cellKey(x + dx, y + dy, std::max<int64_t>(z - 1, 0)));
				const uint32_t to = lowerBound(cellKey(x + dx, y + dy, z + 2));
				if (from < to)
					span[spans++] = {from, to};
			}
		for (uint32_t jj = b; jj < e; ++jj) {
			const uint32_t i = order[jj].second;
			const Eigen::Vector3f &q = points[i];
			d.clear();
			for (int s = 0; s < spans; ++s)
				for (uint32_t j = span[s].first; j < span[s].second; ++j)
					d.push_back(squaredDistance(q, sorted[j]));
			const double fx = (double(q.x()) - lo.x()) * inv - double(x),
				     fy = (double(q.y()) - lo.y()) * inv - double(y),
				     fz = (double(q.z()) - lo.z()) * inv - double(z);
			const double face = h * (1.0 + std::min({fx, 1.0 - fx, fy, 1.0 - fy, fz, 1.0 - fz}));
			const auto kth = d.begin() + k;
			bool settled = d.size() > static_cast<size_t>(k);
			if (settled) {
				std::nth_element(d.begin(), kth, d.end());
				settled = double(*kth) < face * face * (1.0 - 1e-5);
			}
			const float *nearest = d.data();
			size_t count = static_cast<size_t>(k) + 1;
			if (settled) {
				std::sort(d.begin(), kth + 1);
			} else {
				ringSearch(i, best);
				std::sort(best.begin(), best.end());
				nearest = best.data();
				count = best.size();
			}
			double sum = 0.0;
			for (size_t j = 1; j < count; ++j)
				sum += std::sqrt(nearest[j]);
			meanDistance[i] = static_cast<float>(sum / k);
		}
	}
};

} // namespace

NeighbourDistanceResult meanNeighbourDistances(const std::vector<Eigen::Vector3f> &points,
					       const NeighbourDistanceOptions &options)
{
	NeighbourDistanceResult r;
	const size_t n = points.size();
	const int k = options.k;
	r.meanDistance.assign(n, 0.0f);
	if (k <= 0 || n <= static_cast<size_t>(k))
		return r;

	Eigen::Vector3f lo = points[0], hi = points[0];
	for (const auto &p : points) {
		lo = lo.cwiseMin(p);
		hi = hi.cwiseMax(p);
	}
	r.cellMm = cellSize((hi - lo).cast<double>(), n, k, options.cellMm);
	const CellGrid grid(points, k, lo, r.cellMm);
	float *const meanDistance = r.meanDistance.data();
	const int cellCount = static_cast<int>(grid.runs.size() - 1);
	cv::parallel_for_(cv::Range(0, cellCount), [&](const cv::Range &range) {
		std::vector<float> d;
		std::vector<float> best;
		for (int c = range.start; c < range.end; ++c)
			grid.cellMeans(c, d, best, meanDistance);
	}, 16);
	return r;
}

} // namespace relicscan::sl

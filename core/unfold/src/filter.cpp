#include "filter.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <numeric>

#include "relicscan/common/parallel.h"

namespace relicscan::unfold
{

double kthLargestAbs(std::span<const float> v, std::span<const uint8_t> use, size_t rank)
{
	/* On all cores, only the values near the top are ordered. */
	const size_t n = v.size();
	const bool all = use.size() != n;
	auto used = [&](size_t k) { return all || use[k] != 0; };
	rank = std::max<size_t>(rank, 1);
	std::vector<float> chunkMax(chunkCount(n, kPointChunk), 0.0f);
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		float m = 0.0f;
		for (size_t k = begin; k < end; k++)
			if (used(k))
				m = std::max(m, std::abs(v[k]));
		chunkMax[ch] = m;
	});
	const float top = n ? *std::max_element(chunkMax.begin(), chunkMax.end()) : 0.0f;
	if (!(top > 0.0f))
		return 0.0;
	for (float cut = 0.5f * top;; cut *= 0.25f) {
		std::vector<std::vector<float>> parts(chunkMax.size());
		forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
			for (size_t k = begin; k < end; k++)
				if (std::abs(v[k]) >= cut && used(k))
					parts[ch].push_back(std::abs(v[k]));
		});
		std::vector<float> high;
		for (const auto &part : parts)
			high.insert(high.end(), part.begin(), part.end());
		if (high.size() >= rank || cut < 1e-6f * top) {
			if (high.empty())
				return top;
			const size_t r = std::min(rank, high.size());
			std::nth_element(high.begin(), high.begin() + (r - 1), high.end(),
			    std::greater<float>());
			return high[r - 1];
		}
	}
}

FilterResult filterPoints(const FilterInput &in, const FilterOptions &options)
{
	FilterResult result;
	const size_t n = in.d.size();
	if (in.relief.size() != n || in.part.size() != n || in.beyondRows.size() != n)
		return result;
	const float innerBelow = static_cast<float>(-options.wallGapMm);
	/* Dmax past the farthest gammaLeftOut(n); the relief's maximum (relief16's full scale, where a
	 * stray point costs resolution only, and leaving out a small decoration's top would clip it)
	 * past the farthest 1 in 20,000. */
	const size_t rankD = gammaLeftOut(n) + 1, rankR = n / 20000 + 1;
	/* The outer wall: not more than a wall gap inside the smooth surface nor its patch (an
	 * inner wall, a lid), not an appendage or the base, and with its foot on the grid (beyond
	 * the first and last rows D is an extrapolation: the end of a rim turning over). */
	const float *__restrict d = in.d.data(), *__restrict rel = in.relief.data();
	const uint8_t *__restrict part = in.part.data(), *__restrict beyond = in.beyondRows.data();
	auto onWall = [=](size_t k) {
		return (rel[k] >= innerBelow) & (d[k] >= innerBelow) & (part[k] == 0)
		    & (beyond[k] == 0);
	};
	/* Both maxima in one pass on all cores: each chunk's rankD largest |D| and rankR largest
	 * |relief| on the wall (a min-heap each, touched only by a value above its least); the
	 * rank-th largest of their union is the rank-th largest of all (kthLargestAbs when all but
	 * a few are near zero). */
	const size_t chunks = chunkCount(n, kPointChunk);
	std::vector<std::vector<float>> topD(chunks), topR(chunks);
	std::vector<float> maxAll(chunks, 0.0f);
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		/* Each heap starts as rank zeros (a valid min-heap; |values| are >= 0, so the
		 * rank-th largest is the same, or zero where there are fewer: then the fallback, as
		 * before), so that a point costs two comparisons and no size check. */
		std::vector<float> &hd = topD[ch], &hr = topR[ch];
		hd.assign(rankD, 0.0f);
		hr.assign(rankR, 0.0f);
		auto offer = [&](std::vector<float> &h, float a) {
			std::pop_heap(h.begin(), h.end(), std::greater<float>());
			h.back() = a;
			std::push_heap(h.begin(), h.end(), std::greater<float>());
		};
		float ma = 0.0f, floorD = 0.0f, floorR = 0.0f;
		for (size_t k = begin; k < end; k++) {
			const float ad = std::abs(d[k]), ar = std::abs(rel[k]);
			ma = std::max(ma, ad);
			if (onWall(k) && (ad > floorD || ar > floorR)) [[unlikely]] {
				if (ad > floorD) {
					offer(hd, ad);
					floorD = hd.front();
				}
				if (ar > floorR) {
					offer(hr, ar);
					floorR = hr.front();
				}
			}
		}
		maxAll[ch] = ma;
	});
	result.maxAbsD = n ? *std::max_element(maxAll.begin(), maxAll.end()) : 0.0;
	std::vector<uint8_t> wall; // the wall mask, made only for the rare fallback
	auto kth = [&](std::vector<std::vector<float>> &heaps, std::span<const float> values,
		       size_t rank) {
		std::vector<float> high; // at least rank values: each heap holds rank
		for (const auto &h : heaps)
			high.insert(high.end(), h.begin(), h.end());
		if (high.empty())
			return 0.0;
		/* The largest wall value is in its chunk's heap. */
		const float top = *std::max_element(high.begin(), high.end());
		if (!(top > 0.0f))
			return 0.0;
		std::nth_element(
		    high.begin(), high.begin() + (rank - 1), high.end(), std::greater<float>());
		if (high[rank - 1] >= 1e-5f * top)
			return static_cast<double>(high[rank - 1]);
		/* Fewer wall points than the rank, or nearly all at zero. */
		if (wall.empty()) {
			wall.resize(n);
			for (size_t k = 0; k < n; k++)
				wall[k] = onWall(k);
		}
		return kthLargestAbs(values, wall, rank);
	};
	result.gammaDmaxMm = kth(topD, in.d, rankD);
	result.maxAbsRelief = kth(topR, in.relief, rankR);
	const double maxAbs = result.gammaDmaxMm;
	result.gamma.resize(n);
	result.kept.resize(n);
	const float lo = static_cast<float>(options.lo), hi = static_cast<float>(options.hi);
	std::vector<size_t> chunkKept(chunks, 0);
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		/* Locals: a byte stored to kept may alias anything captured by reference. */
		float *__restrict gamma = result.gamma.data();
		uint8_t *__restrict keptOut = result.kept.data();
		const float *__restrict dk = d;
		const uint8_t *__restrict pk = part;
		const double dMax = maxAbs;
		const float gLo = lo, gHi = hi;
		size_t count = 0;
		for (size_t k = begin; k < end; k++) {
			const float g = dMax > 0
			    ? std::min(1.0f, static_cast<float>(std::abs(dk[k]) / dMax))
			    : 0.0f;
			gamma[k] = g;
			const bool keep = g >= gLo && g <= gHi && pk[k] == 0;
			keptOut[k] = keep;
			count += keep;
		}
		chunkKept[ch] = count;
	});
	result.pointsKept = std::accumulate(chunkKept.begin(), chunkKept.end(), size_t(0));
	return result;
}

} // namespace relicscan::unfold

#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "relicscan/common/parallel.h"

namespace relicscan::unfold {

/* A stable counting sort of the items 0 .. n-1 into buckets, on all cores: bucketOf(k) is item
 * k's bucket in [0, buckets), or -1 to leave it out; place(k, at) is told where each kept item
 * goes (items of a bucket keep their order). Chunks of items count per bucket, then each chunk
 * places its items from its own offsets. Returns where each bucket starts (buckets + 1 entries,
 * the last the number of items kept). */
template<typename BucketOf, typename Place>
std::vector<uint32_t> countingSort(size_t n, int buckets, const BucketOf &bucketOf, const Place &place)
{
	const size_t chunks = chunkCount(n, kPointChunk);
	std::vector<uint32_t> counts(chunks * buckets, 0);
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		uint32_t *count = &counts[ch * buckets];
		for (size_t k = begin; k < end; k++)
			if (const int b = bucketOf(k); b >= 0)
				count[b]++;
	});
	/* counts[ch][b] becomes where chunk ch's items of bucket b start. */
	std::vector<uint32_t> start(static_cast<size_t>(buckets) + 1, 0);
	uint32_t at = 0;
	for (int b = 0; b < buckets; b++) {
		start[b] = at;
		for (size_t ch = 0; ch < chunks; ch++) {
			const uint32_t c = counts[ch * buckets + b];
			counts[ch * buckets + b] = at;
			at += c;
		}
	}
	start[buckets] = at;
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		uint32_t *next = &counts[ch * buckets];
		for (size_t k = begin; k < end; k++)
			if (const int b = bucketOf(k); b >= 0)
				place(k, next[b]++);
	});
	return start;
}

} // namespace relicscan::unfold

#pragma once

#include <cstddef>
#include <functional>

namespace relicscan {

/* fn(begin, end, chunk) for consecutive chunks [begin, end) of [0, n), chunkSize items each (the
 * last shorter), on all cores (OpenCV's thread pool). Chunks are numbered from 0 in order, so a
 * caller can keep per-chunk results and join them in order. */
void forChunks(size_t n, size_t chunkSize, const std::function<void(size_t begin, size_t end, size_t chunk)> &fn);

/* How many chunks forChunks makes of n items. */
inline size_t chunkCount(size_t n, size_t chunkSize)
{
	return (n + chunkSize - 1) / chunkSize;
}

/* The chunk size the per-point loops use: large enough that a chunk's call costs nothing. */
inline constexpr size_t kPointChunk = size_t(1) << 16;

} // namespace relicscan

#include "relicscan/common/parallel.h"

#include <algorithm>

#include <opencv2/core/utility.hpp>

namespace relicscan {

void forChunks(size_t n, size_t chunkSize, const std::function<void(size_t, size_t, size_t)> &fn)
{
	const size_t chunks = chunkCount(n, chunkSize);
	cv::parallel_for_(cv::Range(0, static_cast<int>(chunks)), [&](const cv::Range &range) {
		for (int ch = range.start; ch < range.end; ch++) {
			const size_t begin = static_cast<size_t>(ch) * chunkSize;
			fn(begin, std::min(n, begin + chunkSize), static_cast<size_t>(ch));
		}
	});
}

} // namespace relicscan

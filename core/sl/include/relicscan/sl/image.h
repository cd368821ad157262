#pragma once

#include <cstdint>
#include <vector>

namespace relicscan::sl {

/* An 8-bit image, row-major and contiguous, 1 (grey) or 3 (RGB) channels. Kept free of OpenCV
 * types so that capture code, the virtual rig and tests can include it anywhere. */
struct Image {
	int width = 0;
	int height = 0;
	int channels = 1;
	std::vector<uint8_t> data;

	Image() = default;
	Image(int w, int h, int c = 1, uint8_t fill = 0)
		: width(w), height(h), channels(c), data(static_cast<size_t>(w) * h * c, fill) {}

	bool empty() const { return data.empty(); }
	size_t pixels() const { return static_cast<size_t>(width) * height; }
	uint8_t *row(int y) { return data.data() + static_cast<size_t>(y) * width * channels; }
	const uint8_t *row(int y) const { return data.data() + static_cast<size_t>(y) * width * channels; }
	uint8_t at(int x, int y, int c = 0) const { return row(y)[x * channels + c]; }
};

} // namespace relicscan::sl

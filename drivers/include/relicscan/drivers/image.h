#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace relicscan::drivers {

enum class PixelFormat {
	Grey8,
	Grey16, // native-endian uint16, the sensor's bits in the low bits (Y10/Y12/Y16 as given)
	Rgb8,   // R, G, B bytes
};

const char *pixelFormatName(PixelFormat format);
size_t bytesPerPixel(PixelFormat format);

/* A view on pixels someone else owns (an OpenCV Mat, a pattern buffer, a Frame). */
struct ImageView {
	uint32_t width = 0;
	uint32_t height = 0;
	PixelFormat format = PixelFormat::Grey8;
	uint32_t stride = 0; // bytes from one row to the next
	const uint8_t *data = nullptr;

	const uint8_t *row(uint32_t y) const { return data + size_t(y) * stride; }
};

/* A captured image with its timing: owns its pixels, no OpenCV type. */
struct Frame {
	uint32_t width = 0;
	uint32_t height = 0;
	PixelFormat format = PixelFormat::Grey8;
	uint32_t stride = 0;
	std::vector<uint8_t> data;
	uint64_t sequence = 0;    // the device's frame counter (gaps = dropped frames)
	int64_t timestampNs = 0;  // CLOCK_MONOTONIC of the exposure start

	/* Sizes data for width x height in format, rows packed (stride = width * bpp). */
	void allocate(uint32_t w, uint32_t h, PixelFormat f);
	ImageView view() const { return {width, height, format, stride, data.data()}; }
	uint8_t *row(uint32_t y) { return data.data() + size_t(y) * stride; }
	const uint8_t *row(uint32_t y) const { return data.data() + size_t(y) * stride; }
};

} // namespace relicscan::drivers

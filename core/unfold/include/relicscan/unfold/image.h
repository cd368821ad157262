#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace relicscan::unfold {

/* A plain image: rows top to bottom, channels interleaved (RGB), 8 or 16 bits per channel. */
struct Image {
	int width = 0, height = 0, channels = 0, bits = 8;
	std::vector<uint8_t> data; // 16-bit samples in native byte order

	bool empty() const { return data.empty(); }
	const uint8_t *pixel(int x, int y) const
	{
		return data.data() + (static_cast<size_t>(y) * width + x) * channels * (bits / 8);
	}
};

/* An image of the given size and format, every byte set to fill. */
inline Image makeImage(int width, int height, int channels, int bits, uint8_t fill = 0)
{
	Image img;
	img.width = width;
	img.height = height;
	img.channels = channels;
	img.bits = bits;
	img.data.assign(static_cast<size_t>(width) * height * channels * (bits / 8), fill);
	return img;
}

/* The pixels of an Image without owning them (valid while the image's data is not reallocated;
 * moving the Image keeps them). */
struct ImageView {
	int width = 0, height = 0, channels = 0, bits = 8;
	const uint8_t *data = nullptr;
	ImageView() = default;
	ImageView(const Image &image)
		: width(image.width), height(image.height), channels(image.channels), bits(image.bits),
		  data(image.empty() ? nullptr : image.data.data())
	{
	}
	bool empty() const { return data == nullptr; }
};

} // namespace relicscan::unfold

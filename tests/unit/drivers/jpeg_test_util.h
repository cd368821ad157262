#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <vector>

#include <jpeglib.h>

namespace relicscan::drivers::test {

/* A smooth colour test image (JPEG keeps it nearly exact). */
inline std::vector<uint8_t> testImageRgb(uint32_t w, uint32_t h)
{
	std::vector<uint8_t> img(size_t(w) * h * 3);
	for (uint32_t y = 0; y < h; ++y)
		for (uint32_t x = 0; x < w; ++x) {
			uint8_t *p = &img[(size_t(y) * w + x) * 3];
			p[0] = uint8_t(40 + 160 * x / w);
			p[1] = uint8_t(200 - 150 * y / h);
			p[2] = uint8_t(100 + 50 * std::sin(double(x + y) / 20.0));
		}
	return img;
}

inline std::vector<uint8_t> encodeJpeg(const uint8_t *pixels, uint32_t w, uint32_t h, int components,
				       int quality)
{
	jpeg_compress_struct c;
	jpeg_error_mgr err;
	c.err = jpeg_std_error(&err);
	jpeg_create_compress(&c);
	unsigned char *buffer = nullptr;
	unsigned long size = 0;
	jpeg_mem_dest(&c, &buffer, &size);
	c.image_width = w;
	c.image_height = h;
	c.input_components = components;
	c.in_color_space = components == 3 ? JCS_RGB : JCS_GRAYSCALE;
	jpeg_set_defaults(&c);
	jpeg_set_quality(&c, quality, TRUE);
	jpeg_start_compress(&c, TRUE);
	while (c.next_scanline < c.image_height) {
		JSAMPROW row = const_cast<uint8_t *>(pixels) + size_t(c.next_scanline) * w * components;
		jpeg_write_scanlines(&c, &row, 1);
	}
	jpeg_finish_compress(&c);
	std::vector<uint8_t> out(buffer, buffer + size);
	jpeg_destroy_compress(&c);
	free(buffer);
	return out;
}

/* The JPEG with `count` bytes of garbage (not 0xff) inserted before the first marker `marker`
 * (0xc0 SOF0, 0xda SOS, 0xd9 EOI...): libjpeg skips them with JWRN_EXTRANEOUS_DATA ("Corrupt JPEG
 * data: N extraneous bytes before marker 0x..") and decodes the image whole, as on the UVC
 * cameras that send such bytes in every frame. Empty when the marker is not there. */
inline std::vector<uint8_t> withExtraneousBytes(const std::vector<uint8_t> &jpeg, uint8_t marker, size_t count)
{
	for (size_t i = 2; i + 1 < jpeg.size(); ++i)
		if (jpeg[i] == 0xff && jpeg[i + 1] == marker) {
			std::vector<uint8_t> out(jpeg.begin(), jpeg.begin() + long(i));
			for (size_t k = 0; k < count; ++k)
				out.push_back(uint8_t(0x10 + k % 0x60));
			out.insert(out.end(), jpeg.begin() + long(i), jpeg.end());
			return out;
		}
	return {};
}

inline double meanAbsDiff(const std::vector<uint8_t> &a, const std::vector<uint8_t> &b)
{
	if (a.size() != b.size() || a.empty())
		return 1e9;
	double s = 0;
	for (size_t i = 0; i < a.size(); ++i)
		s += std::abs(int(a[i]) - int(b[i]));
	return s / double(a.size());
}

} // namespace relicscan::drivers::test

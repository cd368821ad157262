#pragma once

#include <csetjmp>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <vector>

#include <png.h>

/* PNGs read back with libpng, for the tests that check images by their pixels. */
namespace relicscan::unfold::test
{

struct DecodedPng {
	int width = 0, height = 0, channels = 0, bits = 0;
	double ppm = 0.0; // pixels per metre (pHYs), 0 when absent
	std::vector<uint8_t> data; // rows top to bottom, 16-bit samples in native order
	bool ok = false;

	const uint8_t *pixel(int x, int y) const
	{
		return data.data() + (static_cast<size_t>(y) * width + x) * channels * (bits / 8);
	}
	uint16_t sample16(int x, int y, int c = 0) const
	{
		uint16_t v;
		std::memcpy(&v, pixel(x, y) + 2 * c, 2);
		return v;
	}
};

inline DecodedPng decodePng(const std::vector<uint8_t> &file)
{
	DecodedPng d;
	png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
	png_infop info = png_create_info_struct(png);
	struct Reader {
		const std::vector<uint8_t> *file;
		size_t at = 0;
	} reader {&file};
	if (setjmp(png_jmpbuf(png))) {
		png_destroy_read_struct(&png, &info, nullptr);
		return {};
	}
	png_set_read_fn(png, &reader, [](png_structp p, png_bytep out, png_size_t n) {
		auto *r = static_cast<Reader *>(png_get_io_ptr(p));
		if (r->at + n > r->file->size())
			png_error(p, "truncated");
		std::memcpy(out, r->file->data() + r->at, n);
		r->at += n;
	});
	png_read_info(png, info);
	d.width = static_cast<int>(png_get_image_width(png, info));
	d.height = static_cast<int>(png_get_image_height(png, info));
	d.channels = png_get_channels(png, info);
	d.bits = png_get_bit_depth(png, info);
	png_uint_32 rx = 0, ry = 0;
	int unit = 0;
	if (png_get_pHYs(png, info, &rx, &ry, &unit) && unit == PNG_RESOLUTION_METER)
		d.ppm = rx;
	if (d.bits == 16)
		png_set_swap(png);
	const size_t rowBytes = png_get_rowbytes(png, info);
	d.data.resize(rowBytes * d.height);
	std::vector<png_bytep> rows(d.height);
	for (int y = 0; y < d.height; y++)
		rows[y] = d.data.data() + y * rowBytes;
	png_read_image(png, rows.data());
	png_read_end(png, nullptr);
	png_destroy_read_struct(&png, &info, nullptr);
	d.ok = true;
	return d;
}

/* A PNG file read with libpng (ok false when absent or not a PNG). */
inline DecodedPng readPng(const std::filesystem::path &path)
{
	std::ifstream in(path, std::ios::binary);
	const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), {});
	return decodePng(bytes);
}

} // namespace relicscan::unfold::test

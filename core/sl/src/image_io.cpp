#include "relicscan/sl/image_io.h"

#include <cmath>
#include <cstdio>
#include <memory>

#include <png.h>

namespace relicscan::sl {

PngReadResult readPng(const std::filesystem::path &path, int channels)
{
	PngReadResult r;
	std::unique_ptr<FILE, int (*)(FILE *)> f(std::fopen(path.c_str(), "rb"), &std::fclose);
	if (!f) {
		r.status = {StatusCode::NotFound, "cannot open image " + path.string()};
		return r;
	}
	png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
	png_infop info = png ? png_create_info_struct(png) : nullptr;
	if (!png || !info) {
		png_destroy_read_struct(&png, &info, nullptr);
		r.status = {StatusCode::Internal, "libpng: out of memory"};
		return r;
	}
	std::vector<uint8_t> raw;
	std::vector<png_bytep> rows;
	if (setjmp(png_jmpbuf(png))) {
		png_destroy_read_struct(&png, &info, nullptr);
		r.status = {StatusCode::BadInput, path.string() + " is not a readable PNG"};
		return r;
	}
	png_init_io(png, f.get());
	png_read_info(png, info);
	const png_uint_32 w = png_get_image_width(png, info), h = png_get_image_height(png, info);
	const int colorType = png_get_color_type(png, info);
	const int depth = png_get_bit_depth(png, info);
	if (colorType == PNG_COLOR_TYPE_PALETTE)
		png_set_palette_to_rgb(png);
	if (colorType == PNG_COLOR_TYPE_GRAY && depth < 8)
		png_set_expand_gray_1_2_4_to_8(png);
	if (png_get_valid(png, info, PNG_INFO_tRNS))
		png_set_tRNS_to_alpha(png);
	png_set_strip_alpha(png);
	if (depth == 16)
		png_set_swap(png); /* little-endian 16-bit samples */
	png_read_update_info(png, info);
	const int ch = png_get_channels(png, info);
	const int bytes = png_get_bit_depth(png, info) == 16 ? 2 : 1;
	const size_t stride = png_get_rowbytes(png, info);
	raw.resize(stride * h);
	rows.resize(h);
	for (png_uint_32 y = 0; y < h; ++y)
		rows[y] = raw.data() + y * stride;
	png_read_image(png, rows.data());
	png_destroy_read_struct(&png, &info, nullptr);

	r.image = Image(static_cast<int>(w), static_cast<int>(h), channels);
	if (ch == 1 && bytes == 2)
		r.levels16.resize(static_cast<size_t>(w) * h);
	for (png_uint_32 y = 0; y < h; ++y) {
		const uint8_t *src = rows[y];
		uint8_t *dst = r.image.row(static_cast<int>(y));
		for (png_uint_32 x = 0; x < w; ++x) {
			double c[3];
			for (int k = 0; k < 3; ++k) {
				const int kk = ch >= 3 ? k : 0;
				const uint8_t *p = src + (static_cast<size_t>(x) * ch + kk) * bytes;
				c[k] = bytes == 2 ? (p[0] | (p[1] << 8)) / 257.0 : p[0];
			}
			if (!r.levels16.empty())
				r.levels16[static_cast<size_t>(y) * w + x] = static_cast<uint16_t>(src[2 * x] | (src[2 * x + 1] << 8));
			if (channels == 1) {
				const double g = ch >= 3 ? 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2] : c[0];
				dst[x] = static_cast<uint8_t>(std::lround(g));
			} else {
				for (int k = 0; k < 3; ++k)
					dst[3 * x + k] = static_cast<uint8_t>(std::lround(c[k]));
			}
		}
	}
	return r;
}

} // namespace relicscan::sl

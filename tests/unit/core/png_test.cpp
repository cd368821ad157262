/* PNGs (Sub-filtered rows deflated by png_deflate, the container by libpng) read back exactly with libpng. */
#include <cstring>
#include <random>

#include <gtest/gtest.h>
#include <png.h>

#include "relicscan/unfold/png_writer.h"

using namespace relicscan;
using namespace relicscan::unfold;

namespace {

struct Decoded {
	int width = 0, height = 0, channels = 0, bits = 0;
	double ppm = 0.0;
	std::vector<uint8_t> data; // 16-bit samples in native order
	bool ok = false;
};

Decoded decode(const std::vector<uint8_t> &file)
{
	Decoded d;
	png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
	png_infop info = png_create_info_struct(png);
	struct Reader {
		const std::vector<uint8_t> *file;
		size_t at = 0;
	} reader{&file};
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

Image noisyImage(int width, int height, int channels, int bits, unsigned seed)
{
	Image img = makeImage(width, height, channels, bits);
	std::mt19937 rng(seed);
	for (size_t i = 0; i < img.data.size(); i++)
		img.data[i] = static_cast<uint8_t>(i % 97 < 40 ? 200 : rng()); // runs and noise
	return img;
}

} // namespace

TEST(Png, ColourAndSixteenBitImagesRoundTripWithTheirDensity)
{
	for (const auto &[w, h, ch, bits] : {std::tuple{301, 517, 3, 8}, std::tuple{257, 1000, 1, 16},
					    std::tuple{5, 3, 3, 8}, std::tuple{64, 2000, 1, 8},
					    std::tuple{1200, 1000, 3, 8} /* in bands on all cores */}) {
		const Image img = noisyImage(w, h, ch, bits, static_cast<unsigned>(w * h));
		const std::vector<uint8_t> file = encodePng(img, 300.0);
		const Decoded d = decode(file);
		ASSERT_TRUE(d.ok) << w << "x" << h;
		EXPECT_EQ(d.width, w);
		EXPECT_EQ(d.height, h);
		EXPECT_EQ(d.channels, ch);
		EXPECT_EQ(d.bits, bits);
		EXPECT_NEAR(d.ppm, 300.0 / 0.0254, 0.5);
		EXPECT_TRUE(d.data == img.data) << w << "x" << h << " x" << ch << " " << bits << " bit: pixels differ";
	}
}

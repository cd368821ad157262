/* PNGs (Sub-filtered rows deflated by png_deflate, the container by libpng) read back exactly with libpng. */
#include <cstring>
#include <random>

#include <gtest/gtest.h>

#include "png_read.h"
#include "relicscan/unfold/png_writer.h"

using namespace relicscan;
using namespace relicscan::unfold;
using test::DecodedPng;
using test::decodePng;

namespace {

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
		const DecodedPng d = decodePng(file);
		ASSERT_TRUE(d.ok) << w << "x" << h;
		EXPECT_EQ(d.width, w);
		EXPECT_EQ(d.height, h);
		EXPECT_EQ(d.channels, ch);
		EXPECT_EQ(d.bits, bits);
		EXPECT_NEAR(d.ppm, 300.0 / 0.0254, 0.5);
		EXPECT_TRUE(d.data == img.data) << w << "x" << h << " x" << ch << " " << bits << " bit: pixels differ";
	}
}

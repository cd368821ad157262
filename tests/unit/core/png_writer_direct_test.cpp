/* writePng: the file read back with libpng has the pixels, format and density given; it replaces
 * an older file whole; a folder that does not exist is an error and leaves nothing behind. */
#include <filesystem>

#include <gtest/gtest.h>

#include "png_read.h"
#include "relicscan/unfold/png_writer.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::unfold;

TEST(WritePngDirect, TheFileHoldsThePixelsAndTheDensity)
{
	relicscan::test::TempDir dir;
	/* A colour gradient and a 16-bit ramp over the whole range. */
	Image rgb = makeImage(300, 170, 3, 8);
	for (int y = 0; y < rgb.height; y++)
		for (int x = 0; x < rgb.width; x++) {
			uint8_t *p = rgb.data.data() + (static_cast<size_t>(y) * rgb.width + x) * 3;
			p[0] = static_cast<uint8_t>(x);
			p[1] = static_cast<uint8_t>(y);
			p[2] = static_cast<uint8_t>(x ^ y);
		}
	Image grey16 = makeImage(256, 257, 1, 16);
	auto *g = reinterpret_cast<uint16_t *>(grey16.data.data());
	for (size_t k = 0; k < static_cast<size_t>(grey16.width) * grey16.height; k++)
		g[k] = static_cast<uint16_t>(k);
	const auto a = dir.path() / "rgb.png", b = dir.path() / "grey16.png";
	ASSERT_TRUE(writePng(a, rgb, 300.0).ok());
	ASSERT_TRUE(writePng(b, grey16, 72.0, FileSync::Staged).ok());
	const unfold::test::DecodedPng da = unfold::test::readPng(a), db = unfold::test::readPng(b);
	ASSERT_TRUE(da.ok);
	ASSERT_TRUE(db.ok);
	EXPECT_EQ(da.width, 300);
	EXPECT_EQ(da.height, 170);
	EXPECT_EQ(da.channels, 3);
	EXPECT_EQ(da.bits, 8);
	EXPECT_NEAR(da.ppm, 300.0 / 0.0254, 0.5); // 11811 px/m
	EXPECT_TRUE(da.data == rgb.data);
	EXPECT_EQ(db.channels, 1);
	EXPECT_EQ(db.bits, 16);
	EXPECT_NEAR(db.ppm, 72.0 / 0.0254, 0.5);
	EXPECT_EQ(db.sample16(255, 255), 65535);
	EXPECT_EQ(db.sample16(255, 256), 255); // k = 65791 wraps
	EXPECT_EQ(db.sample16(17, 3), 3 * 256 + 17);
	EXPECT_TRUE(db.data == grey16.data);
	/* A smaller image over it: the file is the new one, whole. */
	ASSERT_TRUE(writePng(a, makeImage(4, 2, 3, 8, 77), 300.0).ok());
	const unfold::test::DecodedPng again = unfold::test::readPng(a);
	ASSERT_TRUE(again.ok);
	EXPECT_EQ(again.width, 4);
	EXPECT_EQ(again.height, 2);
	EXPECT_EQ(again.pixel(3, 1)[2], 77);
	/* Only the two files: no temporary left. */
	EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()), {}), 2);
	EXPECT_FALSE(writePng(dir.path() / "no" / "x.png", rgb, 300.0).ok());
	EXPECT_FALSE(std::filesystem::exists(dir.path() / "no"));
}

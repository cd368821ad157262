/* The PNG rows' deflate (png_deflate.h): its stream inflated by zlib gives back exactly the
 * Sub-filtered rows, whatever the content, the number of bands or the block size; its Huffman
 * code lengths are complete, limited and near the optimum. */
#include <cmath>
#include <numeric>
#include <random>

#include <gtest/gtest.h>
#include <zlib.h>

#include "png_deflate.h"

using namespace relicscan::unfold;

namespace {

/* PNG's Sub filter written out plainly, 16-bit samples big endian. */
std::vector<uint8_t> subFiltered(const Image &img)
{
	const size_t bpp = static_cast<size_t>(img.channels) * img.bits / 8, rowBytes = img.width * bpp;
	std::vector<uint8_t> out;
	std::vector<uint8_t> be(rowBytes);
	for (int y = 0; y < img.height; y++) {
		const uint8_t *row = img.data.data() + y * rowBytes;
		for (size_t i = 0; i < rowBytes; i++)
			be[i] = img.bits == 16 ? row[i ^ 1] : row[i];
		out.push_back(1);
		for (size_t i = 0; i < rowBytes; i++)
			out.push_back(static_cast<uint8_t>(be[i] - (i >= bpp ? be[i - bpp] : 0)));
	}
	return out;
}

struct Inflated {
	int zlibResult = Z_DATA_ERROR;
	std::vector<uint8_t> data;
	size_t compressed = 0;
};

Inflated inflateParts(const PngDeflateResult &r, size_t expectedSize)
{
	std::vector<uint8_t> stream;
	for (const auto &p : r.parts)
		stream.insert(stream.end(), p.data.get(), p.data.get() + p.size);
	Inflated out;
	out.compressed = stream.size();
	out.data.resize(expectedSize + 64);
	uLongf size = out.data.size();
	out.zlibResult = uncompress(out.data.data(), &size, stream.data(), stream.size());
	out.data.resize(size);
	return out;
}

enum class Content { Noise, Flat, Gradient, Shading, Mixed };

Image makeContent(Content c, int width, int height, int channels, int bits, unsigned seed)
{
	Image img = makeImage(width, height, channels, bits);
	std::mt19937 rng(seed);
	const int bytes = bits / 8;
	for (int y = 0; y < height; y++)
		for (int x = 0; x < width; x++)
			for (int ch = 0; ch < channels; ch++) {
				double v = 0;
				switch (c) {
				case Content::Noise: v = rng() % 65536; break;
				case Content::Flat: v = 40 + 50 * ch; break;
				case Content::Gradient: v = 3 * x + 7 * y + 11 * ch; break;
				case Content::Shading:
					v = 120 + 60 * std::sin(x / 37.0 + ch) * std::cos(y / 23.0) + rng() % 5;
					break;
				case Content::Mixed: // background, a bar, shading
					v = x < width / 3 ? 255 : y % 50 < 8 ? 20 * ch : 100 + 50 * std::sin(x * y / 900.0) + rng() % 3;
					break;
				}
				const auto u = static_cast<uint32_t>(std::llround(v)) & (bytes == 2 ? 0xffff : 0xff);
				uint8_t *p = img.data.data() + ((static_cast<size_t>(y) * width + x) * channels + ch) * bytes;
				p[0] = static_cast<uint8_t>(u);
				if (bytes == 2)
					p[1] = static_cast<uint8_t>(u >> 8);
			}
	return img;
}

double costBits(const std::vector<uint32_t> &freq, const std::vector<uint8_t> &len)
{
	double bits = 0;
	for (size_t i = 0; i < freq.size(); i++)
		bits += double(freq[i]) * len[i];
	return bits;
}

/* Kraft's sum of the used codes, in units of 2^-maxBits. */
uint64_t kraft(const std::vector<uint8_t> &len, int maxBits)
{
	uint64_t sum = 0;
	for (uint8_t l : len)
		if (l)
			sum += uint64_t(1) << (maxBits - l);
	return sum;
}

} // namespace

TEST(PngDeflate, InflatesToTheSubFilteredRowsForAnyContentBandsAndBlockSize)
{
	struct Case {
		Content content;
		int width, height, channels, bits;
		int pieces;
		size_t blockBytes;
	};
	const Case cases[] = {
		{Content::Noise, 300, 200, 3, 8, 1, 65536},     // incompressible: stored blocks
		{Content::Noise, 300, 200, 3, 8, 3, 4096},
		{Content::Flat, 1000, 700, 3, 8, 2, 65536},     // long runs, matches one row up
		{Content::Gradient, 640, 480, 3, 8, 2, 65536},  // constant differences: matches one pixel back
		{Content::Gradient, 513, 300, 1, 16, 4, 20000},
		{Content::Shading, 800, 600, 3, 8, 1, 65536},
		{Content::Shading, 800, 600, 3, 8, 2, 1024},
		{Content::Mixed, 2049, 400, 3, 8, 2, 65536},
		{Content::Mixed, 997, 311, 4, 8, 7, 30000},
		{Content::Shading, 11000, 3, 3, 8, 2, 65536}, // a row longer than deflate's window
		{Content::Noise, 1, 1, 1, 8, 1, 65536},
		{Content::Flat, 1, 9, 1, 16, 5, 65536},
		{Content::Mixed, 5, 2, 3, 8, 9, 65536}, // more bands asked than rows
	};
	for (const Case &c : cases) {
		const Image img = makeContent(c.content, c.width, c.height, c.channels, c.bits, c.width + c.height);
		const std::vector<uint8_t> expected = subFiltered(img);
		PngDeflateOptions o;
		o.pieces = c.pieces;
		o.blockBytes = c.blockBytes;
		const PngDeflateResult r = deflatePngRows(img, o);
		const std::string what = std::to_string(c.width) + "x" + std::to_string(c.height) + "x" +
					 std::to_string(c.channels) + "/" + std::to_string(c.bits) + " content " +
					 std::to_string(static_cast<int>(c.content)) + " pieces " + std::to_string(c.pieces);
		ASSERT_GT(r.size, 0u) << what;
		EXPECT_EQ(r.parts.size(), static_cast<size_t>(std::min(c.pieces, c.height))) << what;
		const Inflated inf = inflateParts(r, expected.size());
		ASSERT_EQ(inf.zlibResult, Z_OK) << what; // zlib checks the Adler-32 too
		EXPECT_EQ(inf.compressed, r.size) << what;
		EXPECT_TRUE(inf.data == expected) << what << ": inflated rows differ";
		/* Never more than stored blocks would take (5 bytes a block, the header, the trailer). */
		EXPECT_LE(r.size, expected.size() + 5 * (expected.size() / 1024 + 2 * c.pieces + 2) + 6) << what;
		const bool large = expected.size() > 100000;
		if (large && c.content == Content::Flat) {
			EXPECT_LT(r.size, expected.size() / 100) << what;
		}
		if (large && c.content == Content::Noise) {
			EXPECT_GT(r.storedBlocks, 0u) << what;
		}
		if (large && c.content == Content::Gradient) {
			EXPECT_LT(r.size, expected.size() / 20) << what;
		}
	}
}

TEST(PngDeflate, TheBandsOfAnImageCostAlmostNothingInSize)
{
	const Image img = makeContent(Content::Shading, 2049, 1000, 3, 8, 7);
	PngDeflateOptions one, two;
	two.pieces = 2;
	const size_t a = deflatePngRows(img, one).size, b = deflatePngRows(img, two).size;
	EXPECT_NEAR(static_cast<double>(b), static_cast<double>(a), 0.002 * a);
	/* Shading with a little noise: well under the raw size (the Huffman codes' work). */
	EXPECT_LT(a, 0.6 * img.data.size());
}

TEST(PngDeflate, HuffmanLengthsAreCompleteLimitedAndNearTheOptimum)
{
	/* Fibonacci frequencies make the unlimited code 29 bits deep. */
	std::vector<uint32_t> fib(30);
	fib[0] = fib[1] = 1;
	for (size_t i = 2; i < fib.size(); i++)
		fib[i] = fib[i - 1] + fib[i - 2];
	std::vector<uint8_t> len(fib.size()), unlimited(fib.size());
	huffmanCodeLengths(fib.data(), static_cast<int>(fib.size()), 15, len.data());
	huffmanCodeLengths(fib.data(), static_cast<int>(fib.size()), 32, unlimited.data());
	EXPECT_EQ(*std::max_element(unlimited.begin(), unlimited.end()), 29);
	EXPECT_EQ(*std::max_element(len.begin(), len.end()), 15);
	EXPECT_EQ(kraft(len, 15), uint64_t(1) << 15);
	/* Against the unlimited code (the optimum): no better, and within 1 %. */
	EXPECT_LE(costBits(fib, len), 1.01 * costBits(fib, unlimited));
	EXPECT_GE(costBits(fib, len), costBits(fib, unlimited));

	/* Uniform: all equal lengths; powers of two: the exact -log2 p. */
	std::vector<uint32_t> uniform(256, 5);
	std::vector<uint8_t> l256(256);
	huffmanCodeLengths(uniform.data(), 256, 15, l256.data());
	for (uint8_t l : l256)
		EXPECT_EQ(l, 8);
	const std::vector<uint32_t> pow2 = {64, 0, 32, 16, 8, 4, 2, 1, 1, 0};
	std::vector<uint8_t> lp(pow2.size());
	huffmanCodeLengths(pow2.data(), static_cast<int>(pow2.size()), 15, lp.data());
	EXPECT_EQ(lp, (std::vector<uint8_t>{1, 0, 2, 3, 4, 5, 6, 7, 7, 0}));

	/* One symbol: one bit; none: nothing. */
	const std::vector<uint32_t> single = {0, 0, 9};
	std::vector<uint8_t> ls(3);
	huffmanCodeLengths(single.data(), 3, 15, ls.data());
	EXPECT_EQ(ls, (std::vector<uint8_t>{0, 0, 1}));

	/* Random frequencies with a long tail, limited to 7 bits (the code-length code's limit). */
	std::mt19937 rng(3);
	for (int trial = 0; trial < 50; trial++) {
		std::vector<uint32_t> f(19);
		for (auto &v : f)
			v = rng() % 3 == 0 ? 0 : 1 + (rng() % 1000) * (rng() % 1000) / (1 + rng() % 300);
		std::vector<uint8_t> l(19), u(19);
		huffmanCodeLengths(f.data(), 19, 7, l.data());
		huffmanCodeLengths(f.data(), 19, 30, u.data());
		const int used = static_cast<int>(std::count_if(f.begin(), f.end(), [](uint32_t v) { return v; }));
		if (used >= 2) {
			EXPECT_EQ(kraft(l, 7), uint64_t(1) << 7) << trial;
		}
		EXPECT_LE(*std::max_element(l.begin(), l.end()), 7) << trial;
		for (size_t i = 0; i < f.size(); i++)
			EXPECT_EQ(l[i] == 0, f[i] == 0) << trial;
		EXPECT_LE(costBits(f, l), 1.10 * costBits(f, u)) << trial;
	}
}

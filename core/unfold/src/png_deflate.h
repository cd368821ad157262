#pragma once

/* The zlib stream of an image's PNG scanlines, made for the images relicscan draws: every row
 * Sub-filtered, then a deflate (RFC 1951) that looks for repeats only one pixel back and one row
 * up (flat backgrounds, bars, gradients) and codes everything else with Huffman codes fitted to
 * each block. On the bench jar's five images it takes a third of the time of libdeflate's fastest
 * level (BM_PngDeflate) for files 5 % larger, and it splits: the image's row bands are compressed
 * side by side, each band ending on a byte so that the bands join into one stream. */

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "relicscan/unfold/raster.h"

namespace relicscan::unfold {

struct PngDeflateOptions {
	int pieces = 1;                      // row bands compressed side by side, one thread each
	size_t blockBytes = size_t(1) << 16; // filtered bytes per deflate block, each with its own codes
};

struct PngDeflateResult {
	/* The zlib stream in parts, to be joined in order (one per row band; the first starts with
	 * the zlib header, the last ends with the Adler-32 trailer). Empty on failure. */
	struct Part {
		std::unique_ptr<uint8_t[]> data; // not cleared first: only what is written is touched
		size_t size = 0;
	};
	std::vector<Part> parts;
	size_t size = 0;       // the stream's bytes, all parts
	size_t blocks = 0;     // deflate blocks with Huffman codes
	size_t storedBlocks = 0; // blocks stored as they were (Huffman codes would not have made them smaller)
};

PngDeflateResult deflatePngRows(const ImageView &image, const PngDeflateOptions &options = {});

/* Huffman code lengths of at most maxBits (<= 32) for freq[0..n) (n <= 288): zero for symbols of frequency
 * zero, a single used symbol gets one bit. Minimum-redundancy lengths (Moffat and Katajainen's
 * in-place method), those over maxBits shortened as zlib does. */
void huffmanCodeLengths(const uint32_t *freq, int n, int maxBits, uint8_t *lengths);

} // namespace relicscan::unfold

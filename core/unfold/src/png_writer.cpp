#include "relicscan/unfold/png_writer.h"

#include <algorithm>
#include <cmath>
#include <csetjmp>

#include <libdeflate.h>
#include <opencv2/core/utility.hpp>
#include <png.h>

#include "png_deflate.h"

namespace relicscan::unfold {

namespace {

/* libpng writes the container (signature, IHDR, pHYs, each chunk's CRC): OpenCV's imgcodecs
 * would pull in GDAL and a hundred more libraries at start-up. The rows are filtered and deflated
 * by deflatePngRows (png_deflate.h), in row bands on all cores for a large image. sink(data, size)
 * takes the encoded bytes as they come; false when it failed. */
template<typename Sink>
bool encodePngTo(const ImageView &image, double dpi, Sink &sink)
{
	png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
	if (!png)
		return false;
	png_infop info = png_create_info_struct(png);
	if (!info || setjmp(png_jmpbuf(png))) {
		png_destroy_write_struct(&png, info ? &info : nullptr);
		return false;
	}
	png_set_write_fn(
		png, &sink,
		[](png_structp p, png_bytep data, png_size_t len) { (*static_cast<Sink *>(png_get_io_ptr(p)))(data, len); },
		nullptr);
	const int colorType = image.channels == 3 ? PNG_COLOR_TYPE_RGB
			      : image.channels == 4 ? PNG_COLOR_TYPE_RGBA
						    : PNG_COLOR_TYPE_GRAY;
	png_set_IHDR(png, info, image.width, image.height, image.bits, colorType, PNG_INTERLACE_NONE,
		     PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
	if (dpi > 0) {
		const auto ppm = static_cast<png_uint_32>(std::lround(dpi / 0.0254));
		png_set_pHYs(png, info, ppm, ppm, PNG_RESOLUTION_METER);
	}
	/* Bands of a large image side by side (a band is worth a thread from about a megabyte). */
	const size_t bytes = static_cast<size_t>(image.width) * image.height * image.channels * (image.bits / 8);
	PngDeflateOptions deflateOptions;
	deflateOptions.pieces = static_cast<int>(std::clamp<size_t>(bytes >> 20, 1, std::max(cv::getNumThreads(), 1)));
	const PngDeflateResult idat = deflatePngRows(image, deflateOptions);
	if (idat.size == 0) {
		png_destroy_write_struct(&png, &info);
		return false;
	}
	png_write_info(png, info);
	/* The IDAT chunks are framed here, their CRC by libdeflate's (carry-less multiply: zlib's
	 * crc32, which png_write_chunk calls, took 1.3 % of an unfolding); the same bytes. */
	constexpr size_t kChunk = size_t(1) << 20;
	static const uint8_t kIdat[4] = {'I', 'D', 'A', 'T'};
	const uint32_t idatCrc = libdeflate_crc32(0, kIdat, 4);
	for (const auto &part : idat.parts)
		for (size_t at = 0; at < part.size; at += kChunk) {
			const size_t n = std::min(kChunk, part.size - at);
			const uint32_t crc = libdeflate_crc32(idatCrc, part.data.get() + at, n);
			uint8_t head[8], tail[4];
			png_save_uint_32(head, static_cast<png_uint_32>(n));
			std::copy(kIdat, kIdat + 4, head + 4);
			png_save_uint_32(tail, crc);
			sink(head, 8);
			sink(part.data.get() + at, n);
			sink(tail, 4);
		}
	png_write_chunk(png, reinterpret_cast<png_const_bytep>("IEND"), nullptr, 0);
	png_destroy_write_struct(&png, &info);
	return true;
}

} // namespace

std::vector<uint8_t> encodePng(ImageView image, double dpi)
{
	std::vector<uint8_t> out;
	out.reserve(static_cast<size_t>(image.width) * image.height * image.channels * image.bits / 16);
	auto sink = [&out](const uint8_t *data, size_t len) { out.insert(out.end(), data, data + len); };
	if (!encodePngTo(image, dpi, sink))
		out.clear();
	return out;
}

Status writePng(const std::filesystem::path &path, ImageView image, double dpi, FileSync sync)
{
	if (image.empty())
		return {StatusCode::Internal, "no image to write to " + path.string()};
	AtomicFile file;
	if (Status s = file.open(path); !s.ok())
		return s;
	/* Straight into the file: no copy of the encoded image in memory. */
	auto sink = [&file](const uint8_t *data, size_t len) { (void)file.write(data, len); };
	if (!encodePngTo(image, dpi, sink))
		return {StatusCode::Internal, "cannot encode " + path.string() + " (libpng)"};
	return file.commit(sync);
}

} // namespace relicscan::unfold

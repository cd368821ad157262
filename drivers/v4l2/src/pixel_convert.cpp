#include "relicscan/drivers/v4l2/pixel_convert.h"

#include <algorithm>
#include <cerrno>
#include <cstring>

#include <linux/videodev2.h>

#include "relicscan/drivers/v4l2/mjpeg_decoder.h"

namespace relicscan::drivers {

namespace {

inline uint8_t clamp8(int v)
{
	return uint8_t(v < 0 ? 0 : (v > 255 ? 255 : v));
}

/* BT.601 limited range, 16.16 fixed point. */
inline void yuvToRgb(int y, int u, int v, uint8_t *rgb)
{
	const int c = (y - 16) * 76309;
	const int d = u - 128;
	const int e = v - 128;
	rgb[0] = clamp8((c + 104597 * e + 32768) >> 16);
	rgb[1] = clamp8((c - 25675 * d - 53279 * e + 32768) >> 16);
	rgb[2] = clamp8((c + 132201 * d + 32768) >> 16);
}

inline uint8_t luma(uint8_t r, uint8_t g, uint8_t b)
{
	return uint8_t((77 * r + 150 * g + 29 * b + 128) >> 8);
}

/* Writes one grey sample (8 bit) into the frame's format. */
inline void putGrey(Frame &f, uint8_t *row, uint32_t x, uint8_t g)
{
	if (f.format == PixelFormat::Grey8)
		row[x] = g;
	else if (f.format == PixelFormat::Grey16)
		reinterpret_cast<uint16_t *>(row)[x] = uint16_t(g * 257);
	else
		row[3 * x] = row[3 * x + 1] = row[3 * x + 2] = g;
}

int packedYuv(const uint8_t *data, uint32_t bpl, Frame &f, int yOff, int uOff, int vOff)
{
	for (uint32_t y = 0; y < f.height; ++y) {
		const uint8_t *src = data + size_t(y) * bpl;
		uint8_t *dst = f.row(y);
		for (uint32_t x = 0; x < f.width; ++x) {
			const uint8_t *pair = src + (x & ~1u) * 2;
			const uint8_t Y = pair[(x & 1) ? yOff + 2 : yOff];
			if (f.format == PixelFormat::Rgb8)
				yuvToRgb(Y, pair[uOff], pair[vOff], dst + 3 * x);
			else
				putGrey(f, dst, x, Y);
		}
	}
	return 0;
}

} // namespace

int convertV4l2Image(uint32_t fourcc, const uint8_t *data, size_t bytes, uint32_t bpl, Frame &f)
{
	const uint32_t w = f.width, h = f.height;
	auto need = [&](uint32_t minBpl, size_t total) {
		return bpl >= minBpl && bytes >= total;
	};
	switch (fourcc) {
	case V4L2_PIX_FMT_GREY:
		if (!need(w, size_t(bpl) * (h - 1) + w))
			return -EINVAL;
		for (uint32_t y = 0; y < h; ++y) {
			const uint8_t *src = data + size_t(y) * bpl;
			uint8_t *dst = f.row(y);
			if (f.format == PixelFormat::Grey8)
				std::memcpy(dst, src, w);
			else
				for (uint32_t x = 0; x < w; ++x)
					putGrey(f, dst, x, src[x]);
		}
		return 0;
	case V4L2_PIX_FMT_Y16:
		if (!need(2 * w, size_t(bpl) * (h - 1) + 2 * w))
			return -EINVAL;
		for (uint32_t y = 0; y < h; ++y) {
			const uint8_t *src = data + size_t(y) * bpl;
			uint8_t *dst = f.row(y);
			for (uint32_t x = 0; x < w; ++x) {
				const uint16_t v = uint16_t(src[2 * x] | (src[2 * x + 1] << 8));
				if (f.format == PixelFormat::Grey16)
					reinterpret_cast<uint16_t *>(dst)[x] = v;
				else
					putGrey(f, dst, x, uint8_t(v >> 8));
			}
		}
		return 0;
	case V4L2_PIX_FMT_YUYV:
		if (!need(2 * w, size_t(bpl) * (h - 1) + 2 * w))
			return -EINVAL;
		return packedYuv(data, bpl, f, 0, 1, 3);
	case V4L2_PIX_FMT_UYVY:
		if (!need(2 * w, size_t(bpl) * (h - 1) + 2 * w))
			return -EINVAL;
		return packedYuv(data, bpl, f, 1, 0, 2);
	case V4L2_PIX_FMT_NV12: {
		if (!need(w, size_t(bpl) * h + size_t(bpl) * ((h + 1) / 2 - 1) + w))
			return -EINVAL;
		const uint8_t *uv = data + size_t(bpl) * h;
		for (uint32_t y = 0; y < h; ++y) {
			const uint8_t *src = data + size_t(y) * bpl;
			const uint8_t *uvRow = uv + size_t(y / 2) * bpl;
			uint8_t *dst = f.row(y);
			for (uint32_t x = 0; x < w; ++x) {
				if (f.format == PixelFormat::Rgb8)
					yuvToRgb(src[x], uvRow[x & ~1u], uvRow[(x & ~1u) + 1], dst + 3 * x);
				else
					putGrey(f, dst, x, src[x]);
			}
		}
		return 0;
	}
	case V4L2_PIX_FMT_RGB24:
	case V4L2_PIX_FMT_BGR24: {
		if (!need(3 * w, size_t(bpl) * (h - 1) + 3 * w))
			return -EINVAL;
		const bool bgr = fourcc == V4L2_PIX_FMT_BGR24;
		for (uint32_t y = 0; y < h; ++y) {
			const uint8_t *src = data + size_t(y) * bpl;
			uint8_t *dst = f.row(y);
			for (uint32_t x = 0; x < w; ++x) {
				const uint8_t r = src[3 * x + (bgr ? 2 : 0)], g = src[3 * x + 1],
					      b = src[3 * x + (bgr ? 0 : 2)];
				if (f.format == PixelFormat::Rgb8) {
					dst[3 * x] = r;
					dst[3 * x + 1] = g;
					dst[3 * x + 2] = b;
				} else {
					putGrey(f, dst, x, luma(r, g, b));
				}
			}
		}
		return 0;
	}
	case V4L2_PIX_FMT_MJPEG:
	case V4L2_PIX_FMT_JPEG:
		return decodeJpeg(data, bytes, f);
	default:
		return -ENOTSUP;
	}
}

} // namespace relicscan::drivers

#include "relicscan/drivers/v4l2/v4l2_format.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <limits>

#include <linux/videodev2.h>

namespace relicscan::drivers {

std::vector<uint32_t> v4l2Preference(PixelFormat output)
{
	switch (output) {
	case PixelFormat::Grey8:
		return {V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_Y16, V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_UYVY,
			V4L2_PIX_FMT_NV12, V4L2_PIX_FMT_RGB24, V4L2_PIX_FMT_BGR24, V4L2_PIX_FMT_MJPEG,
			V4L2_PIX_FMT_JPEG};
	case PixelFormat::Grey16:
		return {V4L2_PIX_FMT_Y16, V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_UYVY,
			V4L2_PIX_FMT_NV12, V4L2_PIX_FMT_RGB24, V4L2_PIX_FMT_BGR24, V4L2_PIX_FMT_MJPEG,
			V4L2_PIX_FMT_JPEG};
	case PixelFormat::Rgb8:
		return {V4L2_PIX_FMT_RGB24, V4L2_PIX_FMT_BGR24, V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_UYVY,
			V4L2_PIX_FMT_NV12, V4L2_PIX_FMT_MJPEG, V4L2_PIX_FMT_JPEG};
	}
	return {};
}

bool v4l2CanConvert(uint32_t fourcc, PixelFormat output)
{
	const auto p = v4l2Preference(output);
	return std::find(p.begin(), p.end(), fourcc) != p.end();
}

std::string fourccName(uint32_t f)
{
	std::string s;
	for (int i = 0; i < 4; ++i) {
		char c = char((f >> (8 * i)) & 0xff);
		s += (c >= 32 && c < 127) ? c : '.';
	}
	return s;
}

Result<V4l2FormatChoice> chooseV4l2Format(const std::vector<V4l2SizeOption> &options,
					  const CameraFormat &request)
{
	const auto pref = v4l2Preference(request.format);
	auto rank = [&](uint32_t fourcc) {
		return size_t(std::find(pref.begin(), pref.end(), fourcc) - pref.begin());
	};
	std::vector<const V4l2SizeOption *> usable;
	for (const auto &o : options)
		if (rank(o.fourcc) < pref.size() && o.width > 0 && o.height > 0)
			usable.push_back(&o);
	if (usable.empty()) {
		std::string offered;
		for (const auto &o : options)
			if (offered.find(fourccName(o.fourcc)) == std::string::npos)
				offered += (offered.empty() ? "" : " ") + fourccName(o.fourcc);
		return Result<V4l2FormatChoice>::failure(
			-ENOTSUP, std::string("no pixel format converts to ") +
					  pixelFormatName(request.format) + " (device offers: " +
					  (offered.empty() ? "none" : offered) + ")");
	}

	/* The size. */
	auto area = [](const V4l2SizeOption *o) { return uint64_t(o->width) * o->height; };
	const V4l2SizeOption *size = nullptr;
	for (const auto *o : usable)
		if (o->width == request.width && o->height == request.height)
			size = o;
	if (!size)
		for (const auto *o : usable)
			if (o->width >= request.width && o->height >= request.height &&
			    (!size || area(o) < area(size)))
				size = o;
	if (!size)
		for (const auto *o : usable)
			if (!size || area(o) > area(size))
				size = o;
	const uint32_t w = size->width, h = size->height;

	/* The pixel format at that size. */
	const V4l2SizeOption *best = nullptr;
	for (const auto *o : usable)
		if (o->width == w && o->height == h && (!best || rank(o->fourcc) < rank(best->fourcc)))
			best = o;

	/* The rate: the slowest at least as fast as asked, else the fastest. */
	double fps = 0.0;
	double atLeast = std::numeric_limits<double>::infinity();
	double fastest = 0.0;
	for (double r : best->fps) {
		if (r >= request.fps - 1e-6 && r < atLeast)
			atLeast = r;
		fastest = std::max(fastest, r);
	}
	if (!best->fps.empty())
		fps = std::isfinite(atLeast) ? atLeast : fastest;

	V4l2FormatChoice choice;
	choice.fourcc = best->fourcc;
	choice.width = w;
	choice.height = h;
	choice.fps = fps;
	return choice;
}

} // namespace relicscan::drivers

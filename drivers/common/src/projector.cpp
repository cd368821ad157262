#include "relicscan/drivers/projector.h"

#include <cerrno>
#include <cstdio>
#include <vector>

namespace relicscan::drivers {

int Projector::open()
{
	if (open_)
		return fail(-EBUSY, "open: projector already open");
	DisplayMode mode;
	int ret = doOpen(mode);
	if (ret < 0)
		return ret;
	if (mode.width == 0 || mode.height == 0)
		return fail(-EIO, "open: the display reports an empty mode");
	clearError();
	mode_ = mode;
	open_ = true;
	return 0;
}

int Projector::show(const ImageView &image, int64_t &shownAtNs)
{
	if (!open_)
		return fail(-EPERM, "show: projector not open");
	if (image.format == PixelFormat::Grey16)
		return fail(-EINVAL, "show: images are grey8 or rgb8");
	if (!image.data || image.width == 0 || image.height == 0)
		return fail(-EINVAL, "show: empty image");
	if (image.stride < image.width * bytesPerPixel(image.format))
		return fail(-EINVAL, "show: stride shorter than a row");
	int ret = doShow(image, shownAtNs);
	if (ret == 0)
		shownAtNs += latencyNs_;
	return ret;
}

int Projector::blank(int64_t &shownAtNs)
{
	if (!open_)
		return fail(-EPERM, "blank: projector not open");
	std::vector<uint8_t> black(size_t(mode_.width) * mode_.height, 0);
	ImageView view{mode_.width, mode_.height, PixelFormat::Grey8, mode_.width, black.data()};
	int ret = doShow(view, shownAtNs);
	if (ret == 0)
		shownAtNs += latencyNs_;
	return ret;
}

void Projector::close()
{
	if (open_)
		doClose();
	open_ = false;
}

} // namespace relicscan::drivers

namespace relicscan::drivers {

Result<DisplayMode> parseDisplayMode(const std::string &text)
{
	auto bad = [&] {
		return Result<DisplayMode>::failure(
			-EINVAL, "display mode '" + text + "': expected WIDTHxHEIGHT or WIDTHxHEIGHT@HZ");
	};
	unsigned w = 0, h = 0;
	double hz = 0.0;
	int consumed = 0;
	if (std::sscanf(text.c_str(), "%5ux%5u%n", &w, &h, &consumed) != 2)
		return bad();
	std::string rest = text.substr(size_t(consumed));
	if (!rest.empty()) {
		int c2 = 0;
		if (std::sscanf(rest.c_str(), "@%lf%n", &hz, &c2) != 1 || size_t(c2) != rest.size() ||
		    !(hz > 0.0 && hz < 1000.0))
			return bad();
	}
	if (w == 0 || h == 0 || w > 16384 || h > 16384)
		return bad();
	DisplayMode mode;
	mode.width = w;
	mode.height = h;
	mode.refreshHz = hz;
	mode.name = std::to_string(w) + "x" + std::to_string(h);
	return mode;
}

} // namespace relicscan::drivers

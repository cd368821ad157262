#include "relicscan/drivers/mock/mock_projector.h"

#include <cstring>

#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

int MockProjector::doOpen(DisplayMode &mode)
{
	if (int ret = recorder_.call("open"); ret < 0)
		return fail(ret, "open: injected fault");
	mode = configured_;
	return 0;
}

int MockProjector::doShow(const ImageView &image, int64_t &shownAtNs)
{
	if (int ret = recorder_.call("show " + std::to_string(image.width) + "x" +
					     std::to_string(image.height) + " " + pixelFormatName(image.format),
				     true);
	    ret < 0)
		return fail(ret, ret == -ETIMEDOUT ? "show: no flip event" : "show: injected fault");
	last_.allocate(image.width, image.height, image.format);
	for (uint32_t y = 0; y < image.height; ++y)
		std::memcpy(last_.row(y), image.row(y), last_.stride);
	shownAtNs = monotonicNowNs();
	last_.timestampNs = shownAtNs;
	last_.sequence = shown_++;
	return 0;
}

void MockProjector::doClose()
{
	recorder_.call("close");
}

} // namespace relicscan::drivers

#include "relicscan/drivers/mock/mock_camera.h"

#include <algorithm>
#include <cstring>

#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

int MockCamera::doOpen(const CameraFormat &requested, CameraFormat &granted)
{
	if (int ret = recorder_.call("open " + std::to_string(requested.width) + "x" +
				     std::to_string(requested.height) + " " +
				     pixelFormatName(requested.format));
	    ret < 0)
		return fail(ret, "open: injected fault");
	granted = requested;
	format_ = requested;
	return 0;
}

int MockCamera::doSetControls(const CameraControls &controls)
{
	if (int ret = recorder_.call("controls"); ret < 0)
		return fail(ret, "setControls: injected fault");
	if (controls.exposureUs) {
		controls_.exposureUs = controls.exposureUs;
		controls_.autoExposure = false;
	} else if (controls.autoExposure) {
		controls_.autoExposure = controls.autoExposure;
	}
	if (controls.analogueGain)
		controls_.analogueGain = controls.analogueGain;
	if (controls.whiteBalanceK)
		controls_.whiteBalanceK = controls.whiteBalanceK;
	return 0;
}

int MockCamera::doStart()
{
	if (int ret = recorder_.call("start"); ret < 0)
		return fail(ret, "start: injected fault");
	return 0;
}

int MockCamera::doStop()
{
	if (int ret = recorder_.call("stop"); ret < 0)
		return fail(ret, "stop: injected fault");
	return 0;
}

void MockCamera::doClose()
{
	recorder_.call("close");
}

int MockCamera::doGrab(int64_t notBeforeNs, int64_t, Frame &frame)
{
	if (int ret = recorder_.call("grab", true); ret < 0)
		return fail(ret, ret == -ENODEV ? "grab: device gone" : "grab: injected fault");
	frame.allocate(format_.width, format_.height, format_.format);
	frame.sequence = sequence_++;
	frame.timestampNs = std::max({monotonicNowNs(), notBeforeNs, lastTimestampNs_ + 1});
	lastTimestampNs_ = frame.timestampNs;
	if (generator_) {
		generator_(frame);
		return 0;
	}
	for (uint32_t y = 0; y < frame.height; ++y) {
		uint8_t *row = frame.row(y);
		for (uint32_t x = 0; x < frame.stride; ++x)
			row[x] = uint8_t((x + y) & 0xff);
	}
	frame.data[0] = uint8_t(frame.sequence & 0xff);
	return 0;
}

} // namespace relicscan::drivers

#include "relicscan/drivers/camera.h"

#include <cerrno>
#include <cmath>
#include <cstdio>

#include "relicscan/common/log.h"
#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

int Camera::open(const CameraFormat &requested)
{
	if (open_)
		return fail(-EBUSY, "open: camera already open");
	if (requested.width == 0 || requested.height == 0 || requested.width > 16384 ||
	    requested.height > 16384)
		return fail(-EINVAL, "open: size must be in 1..16384");
	if (!(requested.fps > 0.0) || !std::isfinite(requested.fps))
		return fail(-EINVAL, "open: fps must be > 0");
	CameraFormat granted = requested;
	int ret = doOpen(requested, granted);
	if (ret < 0)
		return ret;
	clearError();
	format_ = granted;
	open_ = true;
	applied_ = {};
	if (configured_.any()) {
		if ((ret = setControls(configured_)) < 0) {
			const std::string why = lastError();
			doClose();
			open_ = false;
			return fail(ret, why + " (the [camera] controls of the config)");
		}
		log::category("camera")->info("{}: controls {}", description(), describeControls(readControls()));
	}
	return 0;
}

std::string describeControls(const CameraControls &c)
{
	char b[96];
	std::string s;
	auto add = [&](const std::string &part) { s += (s.empty() ? "" : ", ") + part; };
	if (c.exposureUs) {
		std::snprintf(b, sizeof b, "exposure %.0f us", *c.exposureUs);
		add(b);
	} else if (c.autoExposure) {
		add(*c.autoExposure ? "auto exposure" : "auto exposure off");
	}
	if (c.analogueGain) {
		std::snprintf(b, sizeof b, "gain %.2f", *c.analogueGain);
		add(b);
	}
	if (c.colourGains) {
		std::snprintf(b, sizeof b, "colour gains %.2f/%.2f", c.colourGains->first, c.colourGains->second);
		add(b);
	}
	if (c.whiteBalanceK) {
		std::snprintf(b, sizeof b, "white balance %.0f K", *c.whiteBalanceK);
		add(b);
	}
	return s.empty() ? "as the camera has them" : s;
}

int Camera::setControls(const CameraControls &controls)
{
	if (!open_)
		return fail(-EPERM, "setControls: camera not open");
	if (controls.exposureUs && !(*controls.exposureUs > 0.0 && *controls.exposureUs <= 60e6))
		return fail(-EINVAL, "setControls: exposureUs must be in (0, 60e6]");
	if (controls.analogueGain && !(*controls.analogueGain >= 1.0 && *controls.analogueGain <= 256.0))
		return fail(-EINVAL, "setControls: analogueGain must be in [1, 256]");
	if (controls.whiteBalanceK &&
	    !(*controls.whiteBalanceK >= 1000.0 && *controls.whiteBalanceK <= 20000.0))
		return fail(-EINVAL, "setControls: whiteBalanceK must be in [1000, 20000]");
	const int ret = doSetControls(controls);
	if (ret == 0) {
		if (controls.exposureUs) {
			applied_.exposureUs = controls.exposureUs;
			applied_.autoExposure.reset();
		} else if (controls.autoExposure) {
			applied_.autoExposure = controls.autoExposure;
			if (*controls.autoExposure)
				applied_.exposureUs.reset();
		}
		if (controls.analogueGain)
			applied_.analogueGain = controls.analogueGain;
		if (controls.whiteBalanceK)
			applied_.whiteBalanceK = controls.whiteBalanceK;
		if (controls.colourGains)
			applied_.colourGains = controls.colourGains;
	}
	return ret;
}

int Camera::start()
{
	if (!open_)
		return fail(-EPERM, "start: camera not open");
	if (streaming_)
		return 0;
	int ret = doStart();
	if (ret < 0)
		return ret;
	streaming_ = true;
	return 0;
}

int Camera::stop()
{
	if (!streaming_)
		return 0;
	streaming_ = false;
	return doStop();
}

void Camera::close()
{
	if (streaming_)
		stop();
	if (open_)
		doClose();
	open_ = false;
}

int Camera::grab(int64_t notBeforeNs, int64_t timeoutNs, Frame &frame)
{
	if (!streaming_)
		return fail(-EPERM, "grab: camera not started");
	if (timeoutNs < 0)
		return fail(-EINVAL, "grab: timeout must be >= 0");
	return doGrab(notBeforeNs, monotonicNowNs() + timeoutNs, frame);
}

} // namespace relicscan::drivers

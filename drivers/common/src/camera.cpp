#include "relicscan/drivers/camera.h"

#include <cerrno>
#include <cmath>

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
	return 0;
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
	return doSetControls(controls);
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

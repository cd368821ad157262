#pragma once

#include <string>

namespace relicscan::drivers {

enum class DeviceKind {
	Turntable,
	Button,
	StatusLed,
	Camera,
	Projector,
};

const char *deviceKindName(DeviceKind kind);

/*
 * What every driver object is: a kind, a description for logs and hw-check, and the reason of
 * its last failure (the errno a call returned says what, lastError() says why).
 */
class Device
{
public:
	virtual ~Device() = default;

	virtual DeviceKind kind() const = 0;
	/* "gpiod:/dev/gpiochip0 step=17 dir=27", "v4l2:/dev/video0 (uvcvideo, HD USB Camera)", ... */
	virtual std::string description() const = 0;

	const std::string &lastError() const { return lastError_; }

protected:
	/* Records why a call failed and returns error (a negative errno) for `return fail(...)`. */
	int fail(int error, std::string message);
	void clearError() { lastError_.clear(); }

private:
	std::string lastError_;
};

} // namespace relicscan::drivers

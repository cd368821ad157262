#include "relicscan/drivers/device.h"

#include "relicscan/common/log.h"
#include "relicscan/drivers/result.h"

namespace relicscan::drivers {

const char *deviceKindName(DeviceKind kind)
{
	switch (kind) {
	case DeviceKind::Turntable:
		return "turntable";
	case DeviceKind::Button:
		return "button";
	case DeviceKind::StatusLed:
		return "status-led";
	case DeviceKind::Camera:
		return "camera";
	case DeviceKind::Projector:
		return "projector";
	}
	return "device";
}

int Device::fail(int error, std::string message)
{
	static const auto logger = log::category("drivers");
	if (error > 0)
		error = -error;
	if (error == 0)
		error = -EIO;
	lastError_ = std::move(message);
	logger->debug("{}: {}: {}", deviceKindName(kind()), lastError_, errorName(error));
	return error;
}

} // namespace relicscan::drivers

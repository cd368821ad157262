#pragma once

#include <string>
#include <vector>

#include "relicscan/drivers/factory.h"

namespace relicscan::drivers {

/* How a driver module hands its creators to the factory (the built-in ones are gathered by the
 * factory itself; others call registerBackend()). */
struct BackendEntry {
	DeviceKind kind;
	std::string scheme;
	Creator create;
};

/* The config of the kind a creator expects, or nullptr (a creator registered for the wrong kind). */
template<typename Config>
const Config *configAs(const DeviceConfig &config)
{
	return std::get_if<Config>(&config);
}

/* A gpiod/v4l2/drm target given as "gpiochip0" / "video0" / "card0" means /dev/... */
std::string devicePath(const std::string &target, const std::string &dir = "/dev/");

} // namespace relicscan::drivers

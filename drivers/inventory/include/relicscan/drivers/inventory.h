#pragma once

#include <string>
#include <vector>

#include "relicscan/drivers/drm/drm_backend.h"
#include "relicscan/drivers/gpiod/gpio_chip.h"
#include "relicscan/drivers/libcamera/libcamera_session.h"
#include "relicscan/drivers/result.h"
#include "relicscan/drivers/v4l2/v4l2_io.h"
#include "relicscan/drivers/v4l2/v4l2_probe.h"

namespace relicscan::drivers {

/* One subsystem of hw-check: what was found, line by line, and what is missing. */
struct InventorySection {
	std::string name;                 // "gpio", "v4l2", "libcamera", "drm"
	std::vector<std::string> lines;   // indented listing
	std::vector<std::string> missing; // one reason a line; empty: the subsystem is usable
	/* The device string hw-check exercises by default: the first capture node, camera, or DRM
	 * card with a display connected (not card0 because it is first: on a Pi that is v3d, which
	 * renders but has no connector). Empty: none usable. */
	std::string preferred;
};

/* Pure formatters (tests give them made-up listings). */
InventorySection formatGpioInventory(const Result<std::vector<GpioChipInfo>> &chips);
InventorySection formatV4l2Inventory(const std::vector<V4l2DeviceInfo> &devices);
InventorySection formatLibcameraInventory(const Result<std::vector<LcCameraListing>> &cameras);
InventorySection formatDrmInventory(const Result<std::vector<DrmCardInfo>> &cards);

/* Lists the real machine: gpiochips, video nodes (through io), libcamera cameras, DRM cards. A
 * subsystem whose driver was not built says so as missing. */
std::vector<InventorySection> takeInventory(V4l2Io &io);

} // namespace relicscan::drivers

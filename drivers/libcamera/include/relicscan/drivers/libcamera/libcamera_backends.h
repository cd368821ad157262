#pragma once

#include <vector>

#include "relicscan/drivers/backend_entry.h"

namespace relicscan::drivers {

/* "libcamera:N" (index) or "libcamera:<id>" for the camera; "libcamera" alone is index 0. */
std::vector<BackendEntry> libcameraBackends();

} // namespace relicscan::drivers

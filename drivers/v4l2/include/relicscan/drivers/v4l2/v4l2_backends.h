#pragma once

#include <vector>

#include "relicscan/drivers/backend_entry.h"

namespace relicscan::drivers {

/* "v4l2:/dev/videoN" (or "v4l2:videoN") for the camera. */
std::vector<BackendEntry> v4l2Backends();

} // namespace relicscan::drivers

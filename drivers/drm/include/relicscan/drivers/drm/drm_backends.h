#pragma once

#include <vector>

#include "relicscan/drivers/backend_entry.h"

namespace relicscan::drivers {

/* "drm:/dev/dri/cardN" (or "drm:cardN") for the projector. */
std::vector<BackendEntry> drmBackends();

} // namespace relicscan::drivers

#pragma once

#include <memory>
#include <vector>

#include "relicscan/drivers/drm/drm_backend.h"

namespace relicscan::drivers {

/* libdrm (the only file that calls it). */
std::unique_ptr<DrmBackend> makeLibdrmBackend();

/* Every /dev/dri/card* with driver and connectors (hw-check). */
Result<std::vector<DrmCardInfo>> listDrmCards();

} // namespace relicscan::drivers

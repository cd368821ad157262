#pragma once

#include <vector>

#include "relicscan/drivers/backend_entry.h"

namespace relicscan::drivers {

/* "gpiod:/dev/gpiochipN" (or "gpiod:gpiochipN") for the turntable, the button and the LED. */
std::vector<BackendEntry> gpiodBackends();

} // namespace relicscan::drivers

#pragma once

#include <vector>

#include "relicscan/drivers/backend_entry.h"

namespace relicscan::drivers {

/* "mock[:faults]" for every kind (see MockFaults). */
std::vector<BackendEntry> mockBackends();

} // namespace relicscan::drivers

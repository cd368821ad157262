#include "relicscan/drivers/clock.h"

#include <time.h>

#include "relicscan/drivers/step_executor.h"

namespace relicscan::drivers {

RELICSCAN_STEPPING_CODE int64_t monotonicNowNs()
{
	timespec ts{};
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return int64_t(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

} // namespace relicscan::drivers

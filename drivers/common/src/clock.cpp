#include "relicscan/drivers/clock.h"

#include <time.h>

namespace relicscan::drivers {

int64_t monotonicNowNs()
{
	timespec ts{};
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return int64_t(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

} // namespace relicscan::drivers

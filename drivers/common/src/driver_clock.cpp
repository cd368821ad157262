#include "relicscan/drivers/driver_clock.h"

#include <cerrno>
#include <time.h>

#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/step_executor.h"

namespace relicscan::drivers {

RELICSCAN_STEPPING_CODE int64_t MonotonicClock::nowNs()
{
	return monotonicNowNs();
}

RELICSCAN_STEPPING_CODE void MonotonicClock::sleepUntilNs(int64_t deadlineNs)
{
	for (;;) {
		const int64_t now = monotonicNowNs();
		if (now >= deadlineNs)
			return;
		if (deadlineNs - now <= kSpinNs)
			continue; // spin the last stretch
		const int64_t wake = deadlineNs - kSpinNs;
		timespec ts{time_t(wake / kNsPerS), long(wake % kNsPerS)};
		while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
		}
	}
}

} // namespace relicscan::drivers

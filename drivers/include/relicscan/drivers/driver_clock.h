#pragma once

#include <cstdint>

namespace relicscan::drivers {

/* The time seam of the drivers that keep time themselves (stepping, LED, debounce). */
class DriverClock
{
public:
	virtual ~DriverClock() = default;
	virtual int64_t nowNs() = 0; // CLOCK_MONOTONIC
	/* Sleeps until an absolute CLOCK_MONOTONIC time (returns at once if it has passed). */
	virtual void sleepUntilNs(int64_t deadlineNs) = 0;
};

/* clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME); the last few microseconds are spun, since a
 * sleep that short overshoots by tens of microseconds on a non-RT kernel. */
class MonotonicClock : public DriverClock
{
public:
	int64_t nowNs() override;
	void sleepUntilNs(int64_t deadlineNs) override;

	static constexpr int64_t kSpinNs = 30'000;
};

} // namespace relicscan::drivers

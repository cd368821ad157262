#pragma once

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>

#include "relicscan/drivers/driver_clock.h"
#include "relicscan/drivers/step_planner.h"

/* Code a stepping thread runs: in a section of its own, so that the thread can lock its pages
 * (__start_relicscan_rt_text .. __stop_relicscan_rt_text) and not the whole program's text. */
#define RELICSCAN_STEPPING_CODE __attribute__((section("relicscan_rt_text"), noinline))

namespace relicscan::drivers {

/* What a schedule drives: the DIR and STEP outputs and (when homing) the HOME input. */
class StepOutput
{
public:
	virtual ~StepOutput() = default;
	virtual int setDirection(bool forward) = 0;
	/* One STEP pulse (its high time is the output's business). */
	virtual int pulse() = 0;
	/* The home switch (only asked while homing). */
	virtual int homeActive(bool &active) = 0;
};

/* StopToken (turntable.h): a stop that cannot be lost. */

struct ExecuteOptions {
	bool stopAtHome = false;     // stop after the step on which the home switch became homeTarget
	bool homeTarget = true;      // (false: backing off the switch until it releases)
	int64_t deadlineNs = 0;      // absolute; 0: none. Past it the move fails with -ETIMEDOUT
	int64_t dirSetupNs = 1'000;  // DIR to first STEP
	int64_t lateThresholdNs = 100'000; // steps later than this are counted as late
	bool rampDownOnStop = true;  // on stop, brake at the schedule's acceleration (else halt)
	/* A step later than this fraction of the next interval re-plans the rest of the move from
	 * the time it went out (no catching up: no burst of overdue steps). */
	double replanFraction = 0.25;
	/* A step later than this fails the move with -ETIME before it goes out (Klipper's "timer
	 * too close"): the table was held still that long at speed and may have slipped. 0: none. */
	int64_t lateLimitNs = 20'000'000;
};

/* How well the clock kept the plan. */
struct ExecutionStats {
	int64_t steps = 0;        // steps made (unsigned; times direction = position change)
	int64_t lateSteps = 0;    // more than lateThresholdNs late
	int64_t maxLateNs = 0;
	int64_t sumLateNs = 0;
	bool homeReached = false;
	int64_t replans = 0;       // re-plans after late steps
	int64_t minIntervalNs = 0; // shortest time between two pulses (0: fewer than two)
	int64_t tooLateStep = 0;   // -ETIME: the step that was too late (1-based), and by how much
	int64_t tooLateNs = 0;

	/* Lateness in powers of two of a microsecond, kept without allocating: bucket 0 is under
	 * 1 us, bucket b in [2^(b-1), 2^b) us, the last everything above. */
	static constexpr int kLateBuckets = 24;
	std::array<int64_t, kLateBuckets> lateHistogram{};

	double meanLateNs() const { return steps ? double(sumLateNs) / double(steps) : 0.0; }
	void countLate(int64_t lateNs)
	{
		const auto us = uint64_t(lateNs / 1000);
		const int b = us == 0 ? 0 : std::min(kLateBuckets - 1, int(std::bit_width(us)));
		++lateHistogram[size_t(b)];
	}
	/* The fraction-quantile of the lateness (0.99: p99), as its bucket's upper edge in ns (an
	 * upper bound within a factor 2; the max for the top bucket): 0 with no steps. */
	int64_t lateQuantileNs(double fraction) const
	{
		int64_t total = 0;
		for (int64_t c : lateHistogram)
			total += c;
		if (total == 0)
			return 0;
		const auto want = int64_t(std::ceil(fraction * double(total)));
		int64_t seen = 0;
		for (int b = 0; b < kLateBuckets; ++b) {
			seen += lateHistogram[size_t(b)];
			if (seen >= want)
				return b == kLateBuckets - 1 ? maxLateNs : std::min(maxLateNs, (int64_t(1) << b) * 1000);
		}
		return maxLateNs;
	}
};

/*
 * Executes a schedule: DIR, then each step at start + stepTimeNs(i) (absolute sleeps, so a step a
 * little late does not delay the ones after it), measuring how late each pulse went out. A step
 * later than replanFraction of the next interval is never caught up (the overdue steps would go
 * out in a burst and a loaded motor stalls): the rest of the move is re-planned from the time it
 * went out and the speed it implied (planMoveFrom, within the acceleration and never faster than
 * the plan). A step later than lateLimitNs fails the move with -ETIME.
 *
 * Returns 0 when done (or home reached), -ECANCELED when stopped, -ETIMEDOUT past the deadline,
 * -ETIME too late, or the output's error. stats.steps is exact in every case. On stop the table
 * brakes from its current speed at the schedule's acceleration, so a load does not slip steps:
 * v^2 / 2a more steps (or the rest of the move when that is shorter), then -ECANCELED; without
 * rampDownOnStop it halts at once. Allocates nothing: it may run on a real-time thread.
 */
int executeSchedule(const StepSchedule &schedule, StepOutput &output, DriverClock &clock,
		    const StopToken &stop, const ExecuteOptions &options, ExecutionStats &stats);
/* The same with a stop flag that the caller owns and resets. */
int executeSchedule(const StepSchedule &schedule, StepOutput &output, DriverClock &clock,
		    const std::atomic<bool> &stop, const ExecuteOptions &options, ExecutionStats &stats);

} // namespace relicscan::drivers

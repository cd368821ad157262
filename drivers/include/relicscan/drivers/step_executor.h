#pragma once

#include <atomic>
#include <cstdint>

#include "relicscan/drivers/driver_clock.h"
#include "relicscan/drivers/step_planner.h"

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

struct ExecuteOptions {
	bool stopAtHome = false;     // stop after the step on which the home switch became homeTarget
	bool homeTarget = true;      // (false: backing off the switch until it releases)
	int64_t deadlineNs = 0;      // absolute; 0: none. Past it the move fails with -ETIMEDOUT
	int64_t dirSetupNs = 1'000;  // DIR to first STEP
	int64_t lateThresholdNs = 100'000; // steps later than this are counted as late
	bool rampDownOnStop = true;  // on stop, brake at the schedule's acceleration (else halt)
};

/* How well the clock kept the plan. */
struct ExecutionStats {
	int64_t steps = 0;        // steps made (unsigned; times direction = position change)
	int64_t lateSteps = 0;    // more than lateThresholdNs late
	int64_t maxLateNs = 0;
	int64_t sumLateNs = 0;
	bool homeReached = false;

	double meanLateNs() const { return steps ? double(sumLateNs) / double(steps) : 0.0; }
};

/*
 * Executes a schedule: DIR, then each step at start + stepTimeNs(i) (absolute sleeps, so a late
 * step does not delay the ones after it), measuring how late each pulse went out. Returns 0 when
 * done (or home reached), -ECANCELED when stop became true, -ETIMEDOUT past the deadline, or the
 * output's error. stats.steps is exact in every case. On stop the table brakes from its current
 * speed at the schedule's acceleration, so a load does not slip steps: v^2 / 2a more steps (or the
 * rest of the move when that is shorter), then -ECANCELED; without rampDownOnStop it halts at once.
 */
int executeSchedule(const StepSchedule &schedule, StepOutput &output, DriverClock &clock,
		    const std::atomic<bool> &stop, const ExecuteOptions &options, ExecutionStats &stats);

} // namespace relicscan::drivers

#include "relicscan/drivers/step_executor.h"

#include <algorithm>
#include <cerrno>
#include <cmath>

namespace relicscan::drivers {

namespace {

struct Stepper {
	StepOutput &output;
	DriverClock &clock;
	const ExecuteOptions &options;
	ExecutionStats &stats;

	int stepAt(int64_t due)
	{
		clock.sleepUntilNs(due);
		const int64_t late = std::max<int64_t>(0, clock.nowNs() - due);
		if (int ret = output.pulse(); ret < 0)
			return ret;
		++stats.steps;
		stats.sumLateNs += late;
		stats.maxLateNs = std::max(stats.maxLateNs, late);
		if (late > options.lateThresholdNs)
			++stats.lateSteps;
		return 0;
	}
};

/* Brakes from step i (made at lastNs) at the schedule's acceleration; the rest of the move if shorter. */
int brake(const StepSchedule &s, int64_t i, int64_t start, Stepper &stepper)
{
	const double v = s.speedAt(i);
	const int64_t rest = s.steps - i;
	const int64_t k = int64_t(std::floor(v * v / (2.0 * s.accel) + 1e-9));
	if (rest <= k) {
		for (int64_t j = i + 1; j <= s.steps; ++j)
			if (int ret = stepper.stepAt(start + s.stepTimeNs(j)); ret < 0)
				return ret;
		return -ECANCELED;
	}
	const int64_t t0 = start + s.stepTimeNs(i);
	for (int64_t j = 1; j <= k; ++j) {
		const double dt = (v - std::sqrt(std::max(0.0, v * v - 2.0 * s.accel * double(j)))) / s.accel;
		if (int ret = stepper.stepAt(t0 + std::llround(dt * 1e9)); ret < 0)
			return ret;
	}
	return -ECANCELED;
}

} // namespace

int executeSchedule(const StepSchedule &schedule, StepOutput &output, DriverClock &clock,
		    const std::atomic<bool> &stop, const ExecuteOptions &options, ExecutionStats &stats)
{
	stats = {};
	if (schedule.steps == 0)
		return 0;
	if (int ret = output.setDirection(schedule.direction > 0); ret < 0)
		return ret;
	const int64_t start = clock.nowNs() + std::max<int64_t>(0, options.dirSetupNs);
	Stepper stepper{output, clock, options, stats};
	for (int64_t i = 1; i <= schedule.steps; ++i) {
		if (stop.load(std::memory_order_relaxed))
			return options.rampDownOnStop && i > 1 ? brake(schedule, i - 1, start, stepper) : -ECANCELED;
		const int64_t due = start + schedule.stepTimeNs(i);
		if (options.deadlineNs && due > options.deadlineNs)
			return -ETIMEDOUT;
		if (int ret = stepper.stepAt(due); ret < 0)
			return ret;
		if (options.stopAtHome) {
			bool active = false;
			if (int ret = output.homeActive(active); ret < 0)
				return ret;
			if (active == options.homeTarget) {
				stats.homeReached = true;
				return 0;
			}
		}
	}
	return 0;
}

} // namespace relicscan::drivers

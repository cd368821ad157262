#include "relicscan/drivers/step_executor.h"

#include <algorithm>
#include <cerrno>

namespace relicscan::drivers {

int executeSchedule(const StepSchedule &schedule, StepOutput &output, DriverClock &clock,
		    const std::atomic<bool> &stop, const ExecuteOptions &options, ExecutionStats &stats)
{
	stats = {};
	if (schedule.steps == 0)
		return 0;
	if (int ret = output.setDirection(schedule.direction > 0); ret < 0)
		return ret;
	const int64_t start = clock.nowNs() + std::max<int64_t>(0, options.dirSetupNs);
	for (int64_t i = 1; i <= schedule.steps; ++i) {
		if (stop.load(std::memory_order_relaxed))
			return -ECANCELED;
		const int64_t due = start + schedule.stepTimeNs(i);
		if (options.deadlineNs && due > options.deadlineNs)
			return -ETIMEDOUT;
		clock.sleepUntilNs(due);
		const int64_t late = std::max<int64_t>(0, clock.nowNs() - due);
		if (int ret = output.pulse(); ret < 0)
			return ret;
		++stats.steps;
		stats.sumLateNs += late;
		stats.maxLateNs = std::max(stats.maxLateNs, late);
		if (late > options.lateThresholdNs)
			++stats.lateSteps;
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

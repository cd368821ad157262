#include "relicscan/drivers/step_executor.h"

#include <algorithm>
#include <cerrno>
#include <cmath>

namespace relicscan::drivers {

namespace {

/* The speed (steps/s) a pulse at nowNs after one at prevNs commands, never above the plan's
 * (and the plan's when within the 0.1 % that whole nanoseconds make). */
RELICSCAN_STEPPING_CODE double commandedSpeed(double planned, int64_t prevNs, int64_t nowNs)
{
	if (nowNs <= prevNs)
		return planned;
	const double actual = 1e9 / double(nowNs - prevNs);
	return actual >= 0.999 * planned ? planned : actual;
}

template<typename Stopped>
RELICSCAN_STEPPING_CODE int execute(const StepSchedule &schedule, StepOutput &output, DriverClock &clock, const Stopped &stopped,
	    const ExecuteOptions &o, ExecutionStats &stats)
{
	stats = {};
	if (schedule.steps == 0)
		return 0;
	if (int ret = output.setDirection(schedule.direction > 0); ret < 0)
		return ret;
	/* Re-plans keep the plan's peak: never faster than it, at its acceleration. */
	const StepperLimits limits{std::max(schedule.speed, schedule.startSpeed), schedule.accel};

	/* The running segment: a schedule whose step j is step base + j of the move, from segStart. */
	StepSchedule seg = schedule;
	int64_t segStart = clock.nowNs() + std::max<int64_t>(0, o.dirSetupNs);
	int64_t base = 0;
	int64_t end = schedule.steps;
	int64_t lastDue = segStart;
	int64_t lastActual = segStart;
	int64_t prevActual = segStart;
	bool braking = false;

	for (int64_t i = 1; i <= end; ++i) {
		if (!braking && stopped()) {
			if (!o.rampDownOnStop || i == 1)
				return -ECANCELED;
			braking = true;
			/* The plan's speed there (after a re-plan: the segment's, which began at the speed the
			 * late step commanded); one long interval of jitter is not a slower table. */
			const double v = seg.speedAt(i - 1 - base);
			const int64_t k = int64_t(std::floor(v * v / (2.0 * schedule.accel) + 1e-9));
			if (k == 0)
				return -ECANCELED;
			if (end - (i - 1) > k) {
				/* Brake now; when the rest is shorter, the segment is slowing to rest already. */
				seg = planMoveFrom(k, v, limits);
				segStart = lastDue;
				base = i - 1;
				end = i - 1 + k;
			}
		}
		const int64_t due = segStart + seg.stepTimeNs(i - base);
		if (o.deadlineNs && due > o.deadlineNs)
			return -ETIMEDOUT;
		clock.sleepUntilNs(due);
		const int64_t woke = clock.nowNs();
		const int64_t late = std::max<int64_t>(0, woke - due);
		if (o.lateLimitNs > 0 && late > o.lateLimitNs) {
			stats.tooLateStep = i;
			stats.tooLateNs = late;
			return -ETIME;
		}
		if (int ret = output.pulse(); ret < 0)
			return ret;
		/* When the pulse had gone out: the thread may also be held off inside the output. */
		const int64_t now = clock.nowNs();
		const int64_t slip = std::max<int64_t>(0, now - due);
		++stats.steps;
		stats.sumLateNs += late;
		stats.maxLateNs = std::max(stats.maxLateNs, late);
		stats.countLate(late);
		if (late > o.lateThresholdNs)
			++stats.lateSteps;
		if (i > 1)
			stats.minIntervalNs = stats.minIntervalNs ? std::min(stats.minIntervalNs, now - lastActual)
								  : now - lastActual;
		prevActual = lastActual;
		lastActual = now;
		lastDue = due;
		if (o.lateLimitNs > 0 && slip > o.lateLimitNs + o.lateThresholdNs) {
			stats.tooLateStep = i;
			stats.tooLateNs = slip;
			return -ETIME;
		}
		if (o.stopAtHome) {
			bool active = false;
			if (int ret = output.homeActive(active); ret < 0)
				return ret;
			if (active == o.homeTarget) {
				stats.homeReached = true;
				return 0;
			}
		}
		if (i == end || slip == 0)
			continue;
		const int64_t planned = seg.stepTimeNs(i + 1 - base) - seg.stepTimeNs(i - base);
		if (double(slip) <= o.replanFraction * double(planned))
			continue; // absolute deadlines absorb it
		/* Re-plan from now at the speed this late step commanded: the next steps speed up from
		 * it at the acceleration, none of them is overdue. */
		const double v = commandedSpeed(seg.speedAt(i - base), prevActual, now);
		int64_t rest = end - i;
		if (braking) {
			/* Still stopping: brake from the lower speed, no speed-up. */
			rest = std::min<int64_t>(rest, int64_t(std::floor(v * v / (2.0 * schedule.accel) + 1e-9)));
			if (rest == 0)
				return -ECANCELED;
			end = i + rest;
		}
		seg = planMoveFrom(rest, v, limits);
		segStart = now;
		base = i;
		lastDue = now;
		++stats.replans;
	}
	return braking ? -ECANCELED : 0;
}

} // namespace

RELICSCAN_STEPPING_CODE int executeSchedule(const StepSchedule &schedule, StepOutput &output, DriverClock &clock, const StopToken &stop,
		    const ExecuteOptions &options, ExecutionStats &stats)
{
	return execute(schedule, output, clock, [&] { return stop.stopped(); }, options, stats);
}

RELICSCAN_STEPPING_CODE int executeSchedule(const StepSchedule &schedule, StepOutput &output, DriverClock &clock,
		    const std::atomic<bool> &stop, const ExecuteOptions &options, ExecutionStats &stats)
{
	return execute(schedule, output, clock, [&] { return stop.load(std::memory_order_relaxed); }, options,
		       stats);
}

} // namespace relicscan::drivers

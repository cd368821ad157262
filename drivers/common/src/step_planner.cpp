#include "relicscan/drivers/step_planner.h"

#include "relicscan/drivers/step_executor.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

namespace relicscan::drivers {

StepperLimits stepperLimits(const StepperConfig &config, bool homing)
{
	const double perDeg = double(config.microstepsPerRevolution()) / 360.0;
	return {(homing ? config.homeSpeedDegS : config.maxSpeedDegS) * perDeg, config.accelDegS2 * perDeg};
}

RELICSCAN_STEPPING_CODE StepSchedule planMove(int64_t microsteps, const StepperLimits &limits)
{
	StepSchedule s;
	s.direction = microsteps < 0 ? -1 : 1;
	s.steps = std::llabs(microsteps);
	s.accel = limits.accel;
	if (s.steps == 0 || !(limits.accel > 0.0) || !(limits.maxSpeed > 0.0))
		return s;

	const double n = double(s.steps);
	const double a = limits.accel;
	const double v = limits.maxSpeed;
	const double d = v * v / (2.0 * a);
	if (2.0 * d <= n) {
		s.speed = v;
		s.rampDistance = d;
		s.rampTime = v / a;
		s.totalTime = 2.0 * s.rampTime + (n - 2.0 * d) / v;
	} else {
		s.rampDistance = n / 2.0;
		s.speed = std::sqrt(a * n);
		s.rampTime = std::sqrt(n / a);
		s.totalTime = 2.0 * s.rampTime;
	}
	s.downDistance = s.rampDistance;
	s.peakSpeed = s.speed;
	s.accelSteps = int64_t(std::floor(s.rampDistance + 1e-9));
	s.decelSteps = s.accelSteps;
	s.cruiseSteps = s.steps - s.accelSteps - s.decelSteps;
	s.durationNs = s.stepTimeNs(s.steps);
	return s;
}

RELICSCAN_STEPPING_CODE StepSchedule planMoveFrom(int64_t microsteps, double startSpeed, const StepperLimits &limits)
{
	if (!(startSpeed > 0.0))
		return planMove(microsteps, limits);
	StepSchedule s;
	s.direction = microsteps < 0 ? -1 : 1;
	s.steps = std::llabs(microsteps);
	s.accel = limits.accel;
	if (s.steps == 0 || !(limits.accel > 0.0) || !(limits.maxSpeed > 0.0))
		return s;

	const double n = double(s.steps);
	const double a = limits.accel;
	const double vmax = limits.maxSpeed;
	const double v0 = std::min(startSpeed, vmax);
	s.startSpeed = v0;
	if (v0 * v0 >= 2.0 * a * n) {
		/* Cannot come to rest within the steps: slow down all the way. */
		s.brakeOnly = true;
		s.endSpeed = std::sqrt(v0 * v0 - 2.0 * a * n);
		s.speed = v0;
		s.downDistance = n;
		s.totalTime = (v0 - s.endSpeed) / a;
		s.peakSpeed = v0;
		s.decelSteps = s.steps;
		s.durationNs = s.stepTimeNs(s.steps);
		return s;
	}
	double vp = vmax;
	if ((vmax * vmax - v0 * v0) / (2.0 * a) + vmax * vmax / (2.0 * a) > n)
		vp = std::max(v0, std::sqrt(a * n + 0.5 * v0 * v0));
	s.speed = vp;
	s.rampDistance = (vp * vp - v0 * v0) / (2.0 * a);
	s.downDistance = vp * vp / (2.0 * a);
	s.rampTime = (vp - v0) / a;
	s.totalTime = s.rampTime + std::max(0.0, n - s.rampDistance - s.downDistance) / vp + vp / a;
	s.peakSpeed = vp;
	s.accelSteps = int64_t(std::floor(s.rampDistance + 1e-9));
	s.decelSteps = std::min(s.steps - s.accelSteps, int64_t(std::floor(s.downDistance + 1e-9)));
	s.cruiseSteps = s.steps - s.accelSteps - s.decelSteps;
	s.durationNs = s.stepTimeNs(s.steps);
	return s;
}

RELICSCAN_STEPPING_CODE int64_t StepSchedule::stepTimeNs(int64_t i) const
{
	if (i <= 0 || steps == 0)
		return 0;
	const double x = double(i);
	const double n = double(steps);
	double t;
	if (brakeOnly)
		t = (startSpeed - std::sqrt(std::max(0.0, startSpeed * startSpeed - 2.0 * accel * x))) / accel;
	else if (x <= rampDistance)
		t = startSpeed > 0.0 ? (std::sqrt(startSpeed * startSpeed + 2.0 * accel * x) - startSpeed) / accel
				     : std::sqrt(2.0 * x / accel);
	else if (x <= n - downDistance)
		t = rampTime + (x - rampDistance) / speed;
	else
		t = totalTime - std::sqrt(2.0 * (n - x) / accel);
	return std::llround(t * 1e9);
}

RELICSCAN_STEPPING_CODE double StepSchedule::speedAt(int64_t i) const
{
	if (steps == 0)
		return 0.0;
	if (i <= 0)
		return startSpeed;
	if (brakeOnly)
		return std::sqrt(std::max(0.0, startSpeed * startSpeed - 2.0 * accel * double(std::min(i, steps))));
	if (i >= steps)
		return 0.0;
	const double x = double(i);
	const double n = double(steps);
	if (x <= rampDistance)
		return std::sqrt(startSpeed * startSpeed + 2.0 * accel * x);
	if (x <= n - downDistance)
		return speed;
	return std::sqrt(2.0 * accel * (n - x));
}

std::vector<int64_t> StepSchedule::stepTimesNs() const
{
	std::vector<int64_t> times;
	times.reserve(size_t(steps));
	for (int64_t i = 1; i <= steps; ++i)
		times.push_back(stepTimeNs(i));
	return times;
}

} // namespace relicscan::drivers

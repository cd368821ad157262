#include "relicscan/drivers/step_planner.h"

#include <cmath>
#include <cstdlib>

namespace relicscan::drivers {

StepperLimits stepperLimits(const StepperConfig &config, bool homing)
{
	const double perDeg = double(config.microstepsPerRevolution()) / 360.0;
	return {(homing ? config.homeSpeedDegS : config.maxSpeedDegS) * perDeg, config.accelDegS2 * perDeg};
}

StepSchedule planMove(int64_t microsteps, const StepperLimits &limits)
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
	s.peakSpeed = s.speed;
	s.accelSteps = int64_t(std::floor(s.rampDistance + 1e-9));
	s.decelSteps = s.accelSteps;
	s.cruiseSteps = s.steps - s.accelSteps - s.decelSteps;
	s.durationNs = s.stepTimeNs(s.steps);
	return s;
}

int64_t StepSchedule::stepTimeNs(int64_t i) const
{
	if (i <= 0 || steps == 0)
		return 0;
	const double x = double(i);
	const double n = double(steps);
	double t;
	if (x <= rampDistance)
		t = std::sqrt(2.0 * x / accel);
	else if (x <= n - rampDistance)
		t = rampTime + (x - rampDistance) / speed;
	else
		t = totalTime - std::sqrt(2.0 * (n - x) / accel);
	return std::llround(t * 1e9);
}

double StepSchedule::speedAt(int64_t i) const
{
	if (i <= 0 || i >= steps || steps == 0)
		return 0.0;
	const double x = double(i);
	const double n = double(steps);
	if (x <= rampDistance)
		return std::sqrt(2.0 * accel * x);
	if (x <= n - rampDistance)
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

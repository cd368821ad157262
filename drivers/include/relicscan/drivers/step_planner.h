#pragma once

#include <cstdint>
#include <vector>

#include "relicscan/drivers/turntable.h"

namespace relicscan::drivers {

/* Limits in microsteps: speed in steps/s, acceleration in steps/s^2. */
struct StepperLimits {
	double maxSpeed = 0.0;
	double accel = 0.0;
};

/* The table's degrees turned into the motor's microsteps (speed, or homeSpeedDegS if homing). */
StepperLimits stepperLimits(const StepperConfig &config, bool homing = false);

/*
 * A planned move: a trapezoidal (or, when too short to reach the speed, triangular) velocity
 * profile from rest to rest, and the time of every step on it. Step i (1..steps) is taken when
 * the profile's position reaches i, so the schedule is symmetric: interval k equals interval
 * steps+1-k. Intervals are counted by phase: accelSteps intervals speed up, decelSteps slow
 * down (= accelSteps), cruiseSteps in between (for a triangle: the one or zero around the peak).
 */
struct StepSchedule {
	int64_t steps = 0;   // number of steps (>= 0)
	int direction = 1;   // +1 or -1
	int64_t accelSteps = 0;
	int64_t cruiseSteps = 0;
	int64_t decelSteps = 0;
	double peakSpeed = 0.0;  // steps/s actually reached
	int64_t durationNs = 0;  // time of the last step

	/* Time of step i (1..steps) from the start of the move, rounded to ns. */
	int64_t stepTimeNs(int64_t i) const;
	/* The profile's speed (steps/s) where step i is taken. */
	double speedAt(int64_t i) const;
	/* All step times: only for short moves and tests (a long move is 8 bytes a step). */
	std::vector<int64_t> stepTimesNs() const;

	/* The profile: acceleration, cruise speed, length of the speed-up in steps, times in s. */
	double accel = 0.0;
	double speed = 0.0;
	double rampDistance = 0.0;
	double rampTime = 0.0;
	double totalTime = 0.0;
	/* planMoveFrom(): the speed at step 0 (0 from rest) and the length of the slow-down (equal
	 * to rampDistance from rest). brakeOnly: too fast to stop within the steps at accel, the
	 * whole schedule slows down at accel and its last step is taken at endSpeed > 0. */
	double startSpeed = 0.0;
	double downDistance = 0.0;
	bool brakeOnly = false;
	double endSpeed = 0.0;
};

/* Pure: no clock, no GPIO. microsteps may be negative (direction -1). Limits must be > 0. */
StepSchedule planMove(int64_t microsteps, const StepperLimits &limits);

/*
 * The same from a moving start: at step 0 the table already turns at startSpeed (steps/s, >= 0,
 * clamped to maxSpeed). It speeds up at accel to the peak, cruises, and slows down at accel to
 * rest on the last step; when startSpeed^2 / 2a exceeds the steps it only slows down (brakeOnly).
 * The executor re-plans with it after a late step, and brakes with it on stop(). Pure.
 */
StepSchedule planMoveFrom(int64_t microsteps, double startSpeed, const StepperLimits &limits);

} // namespace relicscan::drivers

#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

#include "relicscan/drivers/step_planner.h"

using namespace relicscan::drivers;

namespace {

/* Speeds between steps: 1 / interval, in steps/s. */
std::vector<double> speeds(const std::vector<int64_t> &t)
{
	std::vector<double> v;
	int64_t prev = 0;
	for (int64_t x : t) {
		v.push_back(1e9 / double(x - prev));
		prev = x;
	}
	return v;
}

} // namespace

TEST(StepPlanner, TrapezoidStepCountsExact)
{
	/* v^2 / 2a = 4000^2 / 16000 = 1000 steps of ramp each way. */
	const StepSchedule s = planMove(10000, {4000.0, 8000.0});
	EXPECT_EQ(s.steps, 10000);
	EXPECT_EQ(s.direction, 1);
	EXPECT_EQ(s.accelSteps, 1000);
	EXPECT_EQ(s.decelSteps, 1000);
	EXPECT_EQ(s.cruiseSteps, 8000);
	EXPECT_DOUBLE_EQ(s.peakSpeed, 4000.0);
	/* 0.5 s up, 8000 / 4000 = 2 s cruise, 0.5 s down */
	EXPECT_EQ(s.durationNs, 3'000'000'000);
	EXPECT_EQ(s.stepTimeNs(1000), 500'000'000); // end of the ramp: v / a
	EXPECT_EQ(s.stepTimeNs(1), int64_t(std::llround(std::sqrt(2.0 / 8000.0) * 1e9)));
	EXPECT_EQ(s.stepTimeNs(1001) - s.stepTimeNs(1000), 250'000); // cruise: 1 / 4000 s
}

TEST(StepPlanner, TriangleWhenTooShort)
{
	const StepSchedule s = planMove(-501, {4000.0, 8000.0});
	EXPECT_EQ(s.steps, 501);
	EXPECT_EQ(s.direction, -1);
	EXPECT_EQ(s.accelSteps, 250);
	EXPECT_EQ(s.decelSteps, 250);
	EXPECT_EQ(s.cruiseSteps, 1);
	EXPECT_NEAR(s.peakSpeed, std::sqrt(8000.0 * 501), 1e-9);
	EXPECT_LT(s.peakSpeed, 4000.0);
	/* total 2 sqrt(n / a) */
	EXPECT_NEAR(double(s.durationNs), 2e9 * std::sqrt(501.0 / 8000.0), 1.0);

	const StepSchedule even = planMove(500, {4000.0, 8000.0});
	EXPECT_EQ(even.accelSteps, 250);
	EXPECT_EQ(even.cruiseSteps, 0);
}

TEST(StepPlanner, LimitsHeld)
{
	const double vmax = 3000.0, amax = 5000.0;
	for (int64_t n : {1, 2, 3, 17, 900, 1800, 1801, 25000}) {
		const StepSchedule s = planMove(n, {vmax, amax});
		const auto t = s.stepTimesNs();
		ASSERT_EQ(int64_t(t.size()), n);
		ASSERT_TRUE(std::is_sorted(t.begin(), t.end()));
		const auto v = speeds(t);
		/* no interval shorter than 1 / vmax (less the 1 ns of rounding) */
		for (size_t k = 0; k < v.size(); ++k)
			ASSERT_GE(1e9 / v[k], 1e9 / vmax - 1.0) << "n " << n << " interval " << k;
		/* Acceleration between successive intervals, over the time between their midpoints. */
		for (size_t k = 1; k < v.size(); ++k) {
			const double dt = 0.5 * double(t[k] - (k >= 2 ? t[k - 2] : 0)) * 1e-9;
			ASSERT_LE(std::abs(v[k] - v[k - 1]) / dt, amax * 1.01) << "n " << n << " k " << k;
		}
	}
}

TEST(StepPlanner, RampsSymmetric)
{
	for (int64_t n : {2, 7, 1000, 2001, 12345}) {
		const StepSchedule s = planMove(n, {2500.0, 6000.0});
		const auto t = s.stepTimesNs();
		std::vector<int64_t> intervals;
		int64_t prev = 0;
		for (int64_t x : t) {
			intervals.push_back(x - prev);
			prev = x;
		}
		for (size_t k = 0; k < intervals.size(); ++k)
			ASSERT_NEAR(intervals[k], intervals[intervals.size() - 1 - k], 2)
				<< "n " << n << " k " << k;
	}
}

TEST(StepPlanner, StepperLimitsFromTheTable)
{
	StepperConfig c;
	c.fullStepsPerRev = 200;
	c.microsteps = 16;
	c.gearRatio = 4.5;
	c.maxSpeedDegS = 45.0;
	c.accelDegS2 = 90.0;
	c.homeSpeedDegS = 9.0;
	const auto l = stepperLimits(c);
	EXPECT_DOUBLE_EQ(l.maxSpeed, 45.0 * 40.0); // 14400 / 360 = 40 microsteps per degree
	EXPECT_DOUBLE_EQ(l.accel, 3600.0);
	EXPECT_DOUBLE_EQ(stepperLimits(c, true).maxSpeed, 360.0);
}

TEST(StepPlanner, ZeroAndBadLimits)
{
	EXPECT_EQ(planMove(0, {1000, 1000}).steps, 0);
	EXPECT_EQ(planMove(0, {1000, 1000}).durationNs, 0);
	const auto bad = planMove(100, {0.0, 1000});
	EXPECT_EQ(bad.durationNs, 0);
	EXPECT_EQ(bad.accelSteps + bad.cruiseSteps + bad.decelSteps, 0);
}

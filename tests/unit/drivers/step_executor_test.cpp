#include <cerrno>
#include <cmath>

#include <gtest/gtest.h>

#include "fake_gpio_chip.h"
#include "relicscan/drivers/step_executor.h"

using namespace relicscan::drivers;
using relicscan::drivers::test::FakeClock;

namespace {

struct RecordingOutput : StepOutput {
	FakeClock *clock = nullptr;
	std::vector<bool> dirs;
	std::vector<int64_t> pulses;
	int failAfter = -1;
	int64_t homeAfter = -1;
	std::atomic<bool> *stopAfterFlag = nullptr;
	int64_t stopAfter = -1;

	int setDirection(bool forward) override
	{
		dirs.push_back(forward);
		return 0;
	}
	int pulse() override
	{
		if (failAfter >= 0 && int64_t(pulses.size()) >= failAfter)
			return -EIO;
		pulses.push_back(clock->nowNs());
		if (stopAfterFlag && int64_t(pulses.size()) == stopAfter)
			*stopAfterFlag = true;
		return 0;
	}
	int homeActive(bool &active) override
	{
		active = homeAfter >= 0 && int64_t(pulses.size()) >= homeAfter;
		return 0;
	}
};

} // namespace

TEST(StepExecutor, StepsAtThePlannedTimes)
{
	FakeClock clock;
	RecordingOutput out;
	out.clock = &clock;
	std::atomic<bool> stop{false};
	const StepSchedule s = planMove(-3000, {2000.0, 4000.0});
	ExecuteOptions o;
	o.dirSetupNs = 5'000;
	ExecutionStats stats;
	const int64_t start = clock.nowNs();
	ASSERT_EQ(executeSchedule(s, out, clock, stop, o, stats), 0);
	ASSERT_EQ(out.dirs, std::vector<bool>{false});
	ASSERT_EQ(out.pulses.size(), 3000u);
	for (int64_t i = 1; i <= 3000; ++i)
		ASSERT_EQ(out.pulses[size_t(i - 1)], start + 5'000 + s.stepTimeNs(i));
	EXPECT_EQ(stats.steps, 3000);
	EXPECT_EQ(stats.maxLateNs, 0);
	EXPECT_EQ(stats.lateSteps, 0);
}

TEST(StepExecutor, LatenessMeasuredAndNotCarriedOver)
{
	FakeClock clock;
	clock.makeLate(100, 250'000); // every 100th sleep wakes 250 us late
	RecordingOutput out;
	out.clock = &clock;
	std::atomic<bool> stop{false};
	const StepSchedule s = planMove(1000, {1000.0, 100000.0}); // mostly 1 ms apart
	ExecuteOptions o;
	o.dirSetupNs = 0;
	o.lateThresholdNs = 100'000;
	ExecutionStats stats;
	const int64_t start = clock.nowNs();
	ASSERT_EQ(executeSchedule(s, out, clock, stop, o, stats), 0);
	EXPECT_EQ(stats.lateSteps, 10);
	EXPECT_EQ(stats.maxLateNs, 250'000);
	EXPECT_EQ(stats.sumLateNs, 10 * 250'000);
	EXPECT_NEAR(stats.meanLateNs(), 2500.0, 1e-9);
	/* absolute deadlines: the step after a late one is on time again */
	EXPECT_EQ(out.pulses[100], start + s.stepTimeNs(101));
	EXPECT_EQ(out.pulses[998], start + s.stepTimeNs(999));
}

TEST(StepExecutor, StopAndFailureKeepTheCount)
{
	FakeClock clock;
	RecordingOutput out;
	out.clock = &clock;
	std::atomic<bool> stop{false};
	out.stopAfterFlag = &stop;
	out.stopAfter = 123;
	ExecutionStats stats;
	const StepSchedule s = planMove(1000, {1000.0, 2000.0});
	ExecuteOptions halt;
	halt.rampDownOnStop = false;
	EXPECT_EQ(executeSchedule(s, out, clock, stop, halt, stats), -ECANCELED);
	EXPECT_EQ(stats.steps, 123);

	RecordingOutput failing;
	failing.clock = &clock;
	failing.failAfter = 77;
	std::atomic<bool> never{false};
	EXPECT_EQ(executeSchedule(s, failing, clock, never, {}, stats), -EIO);
	EXPECT_EQ(stats.steps, 77);
}

TEST(StepExecutor, HomeAndDeadline)
{
	FakeClock clock;
	RecordingOutput out;
	out.clock = &clock;
	out.homeAfter = 450;
	std::atomic<bool> stop{false};
	ExecuteOptions o;
	o.stopAtHome = true;
	ExecutionStats stats;
	const StepSchedule s = planMove(2000, {500.0, 1000.0}); // 4.5 s
	ASSERT_EQ(executeSchedule(s, out, clock, stop, o, stats), 0);
	EXPECT_TRUE(stats.homeReached);
	EXPECT_EQ(stats.steps, 450);

	RecordingOutput never;
	never.clock = &clock;
	o.deadlineNs = clock.nowNs() + 2'000'000'000;
	ASSERT_EQ(executeSchedule(s, never, clock, stop, o, stats), -ETIMEDOUT);
	EXPECT_FALSE(stats.homeReached);
	/* the steps due within the 2 s (less the 1 us DIR setup) went out, no more */
	int64_t due = 0;
	for (int64_t i = 1; i <= s.steps; ++i)
		due += s.stepTimeNs(i) + 1'000 <= 2'000'000'000;
	EXPECT_EQ(stats.steps, due);
	EXPECT_GT(due, 500);
}

TEST(StepExecutor, StopBrakesAtTheScheduledDeceleration)
{
	FakeClock clock;
	RecordingOutput out;
	out.clock = &clock;
	std::atomic<bool> stop{false};
	out.stopAfterFlag = &stop;
	out.stopAfter = 3000; // cruising at 4000 steps/s
	const double a = 8000.0;
	const StepSchedule s = planMove(10000, {4000.0, a});
	ExecutionStats stats;
	EXPECT_EQ(executeSchedule(s, out, clock, stop, {}, stats), -ECANCELED);
	/* braking distance v^2 / 2a = 1000 steps */
	EXPECT_EQ(stats.steps, 4000);
	ASSERT_EQ(out.pulses.size(), 4000u);
	std::vector<double> v;
	for (size_t k = 3000; k < out.pulses.size(); ++k)
		v.push_back(1e9 / double(out.pulses[k] - out.pulses[k - 1]));
	EXPECT_NEAR(v.front(), 4000.0, 60.0);               // no jump in speed at the stop
	EXPECT_NEAR(v.back(), 1.0 / std::sqrt(2.0 / a), 1.0); // the last interval of a ramp to rest
	for (size_t k = 1; k < v.size(); ++k)
		ASSERT_LE(v[k], v[k - 1] + 1e-6) << k; // only slowing down
	/* deceleration over 10 intervals (one interval's 1 ns rounding is 1 % of a*dt at this speed) */
	auto mid = [&](size_t k) { return 0.5e-9 * double(out.pulses[3000 + k] + out.pulses[2999 + k]); };
	for (size_t k = 10; k < v.size(); ++k)
		ASSERT_LE((v[k - 10] - v[k]) / (mid(k) - mid(k - 10)), a * 1.01) << k;
	/* braking took v / a = 0.5 s */
	EXPECT_NEAR(double(out.pulses.back() - out.pulses[2999]), 0.5e9, 1e3);
}

TEST(StepExecutor, StopNearTheEndFinishesTheRamp)
{
	FakeClock clock;
	RecordingOutput out;
	out.clock = &clock;
	std::atomic<bool> stop{false};
	out.stopAfterFlag = &stop;
	out.stopAfter = 9500; // already decelerating, 500 steps to go, braking distance 500
	const StepSchedule s = planMove(10000, {4000.0, 8000.0});
	ExecutionStats stats;
	const int64_t start = clock.nowNs() + 1000;
	EXPECT_EQ(executeSchedule(s, out, clock, stop, {}, stats), -ECANCELED);
	EXPECT_EQ(stats.steps, 10000);
	EXPECT_EQ(out.pulses.back(), start + s.durationNs);
}

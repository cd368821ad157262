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

TEST(StepExecutor, SmallLatenessAbsorbedByAbsoluteDeadlines)
{
	FakeClock clock;
	clock.makeLate(100, 200'000); // every 100th sleep wakes 200 us late: a fifth of the interval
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
	EXPECT_EQ(stats.maxLateNs, 200'000);
	EXPECT_EQ(stats.sumLateNs, 10 * 200'000);
	EXPECT_NEAR(stats.meanLateNs(), 2000.0, 1e-9);
	EXPECT_EQ(stats.replans, 0);
	/* under replanFraction of the interval: the step after a late one is on time again, and the
	 * interval between them is still 0.8 of the plan's */
	EXPECT_EQ(out.pulses[100], start + s.stepTimeNs(101));
	EXPECT_EQ(out.pulses[998], start + s.stepTimeNs(999));
	EXPECT_EQ(stats.minIntervalNs, s.stepTimeNs(101) - s.stepTimeNs(100) - 200'000);
	/* 990 steps on time, 10 at 200 us (bucket [128, 256) us): the median under 1 us, p99 too
	 * (990 of 1000), p99.5 the late ones' bucket, bounded by the max */
	EXPECT_EQ(stats.lateHistogram[0], 990);
	EXPECT_EQ(stats.lateHistogram[8], 10);
	EXPECT_EQ(stats.lateQuantileNs(0.5), 1000);
	EXPECT_EQ(stats.lateQuantileNs(0.99), 1000);
	EXPECT_EQ(stats.lateQuantileNs(0.995), 200'000);
	EXPECT_EQ(stats.lateQuantileNs(1.0), 200'000);
	EXPECT_EQ(ExecutionStats{}.lateQuantileNs(0.99), 0);
}

/* A step 3 ms late while cruising at 4000 steps/s (12 intervals): the overdue steps must not go
 * out at once (that burst stalls a loaded motor). The rest is re-planned from the late step. */
TEST(StepExecutor, LateStepIsNeverCaughtUpInABurst)
{
	FakeClock clock;
	RecordingOutput out;
	out.clock = &clock;
	std::atomic<bool> stop{false};
	const double a = 8000.0;
	const StepSchedule s = planMove(10000, {4000.0, a});
	clock.lateOnce(3000, 3'000'000);
	ExecuteOptions o;
	o.dirSetupNs = 0;
	ExecutionStats stats;
	const int64_t start = clock.nowNs();
	ASSERT_EQ(executeSchedule(s, out, clock, stop, o, stats), 0);
	ASSERT_EQ(out.pulses.size(), 10000u);
	EXPECT_EQ(stats.steps, 10000);
	EXPECT_EQ(stats.replans, 1);
	EXPECT_EQ(stats.maxLateNs, 3'000'000);
	/* every interval at least the plan's for that step (2 ns of rounding) */
	int64_t prev = start;
	std::vector<double> v;
	for (int64_t i = 1; i <= 10000; ++i) {
		const int64_t interval = out.pulses[size_t(i - 1)] - prev;
		ASSERT_GE(interval, s.stepTimeNs(i) - s.stepTimeNs(i - 1) - 2) << "step " << i;
		v.push_back(1e9 / double(interval));
		prev = out.pulses[size_t(i - 1)];
	}
	EXPECT_GE(stats.minIntervalNs, 250'000 - 2);
	/* the late step is where the speed dropped; from there it speeds up at no more than a (2 %:
	 * speeds taken from whole intervals on a ramp from a moving start) */
	EXPECT_NEAR(v[2999], 1e9 / 3'250'000.0, 1.0);
	for (size_t k = 3000; k < v.size(); ++k) {
		if (v[k] <= v[k - 1])
			continue;
		const double dt = 0.5 * double(out.pulses[k] - out.pulses[k - 2]) * 1e-9;
		ASSERT_LE((v[k] - v[k - 1]) / dt, a * 1.02) << k;
	}
	/* back at full speed later, and at rest at the end as planned */
	EXPECT_NEAR(v[6000], 4000.0, 1.0);
	EXPECT_NEAR(v.back(), 1.0 / std::sqrt(2.0 / a), 1.0);
	/* the move took longer than planned by the stall and the speed-up again */
	EXPECT_GT(out.pulses.back() - start, s.durationNs + 3'000'000);
}

TEST(StepExecutor, TooLateFailsTheMove)
{
	FakeClock clock;
	RecordingOutput out;
	out.clock = &clock;
	std::atomic<bool> stop{false};
	const StepSchedule s = planMove(5000, {4000.0, 8000.0});
	clock.lateOnce(2500, 25'000'000);
	ExecuteOptions o;
	o.lateLimitNs = 20'000'000;
	ExecutionStats stats;
	EXPECT_EQ(executeSchedule(s, out, clock, stop, o, stats), -ETIME);
	EXPECT_EQ(stats.steps, 2499); // the late one did not go out
	EXPECT_EQ(stats.tooLateStep, 2500);
	EXPECT_EQ(stats.tooLateNs, 25'000'000);
	EXPECT_EQ(out.pulses.size(), 2499u);
}

TEST(StepExecutor, StopTokenSeesAStopMadeBeforeTheMove)
{
	FakeClock clock;
	RecordingOutput out;
	out.clock = &clock;
	std::atomic<uint64_t> requests{3};
	const StepSchedule s = planMove(100, {1000.0, 2000.0});
	ExecutionStats stats;
	EXPECT_EQ(executeSchedule(s, out, clock, StopToken{&requests, 2}, {}, stats), -ECANCELED);
	EXPECT_TRUE(out.pulses.empty());
	EXPECT_EQ(executeSchedule(s, out, clock, StopToken{&requests, 3}, {}, stats), 0);
	EXPECT_EQ(out.pulses.size(), 100u);
}

TEST(StepPlanner, FromAMovingStart)
{
	const StepperLimits l{4000.0, 8000.0};
	/* from 2000 steps/s: up to 4000 in (4000^2 - 2000^2) / 2a = 750 steps, down in 1000 */
	const StepSchedule s = planMoveFrom(5000, 2000.0, l);
	EXPECT_FALSE(s.brakeOnly);
	EXPECT_NEAR(s.rampDistance, 750.0, 1e-9);
	EXPECT_NEAR(s.downDistance, 1000.0, 1e-9);
	EXPECT_DOUBLE_EQ(s.speedAt(0), 2000.0);
	EXPECT_NEAR(s.speedAt(750), 4000.0, 1e-9);
	EXPECT_NEAR(1e9 / double(s.stepTimeNs(1)), 2000.0, 5.0);
	/* (4000 - 2000) / a + 3250 / 4000 + 4000 / a */
	EXPECT_NEAR(double(s.durationNs), 1e9 * (0.25 + 0.8125 + 0.5), 2.0);
	/* too fast to stop in 100 steps: slows down at a all the way */
	const StepSchedule b = planMoveFrom(100, 4000.0, l);
	EXPECT_TRUE(b.brakeOnly);
	EXPECT_NEAR(b.endSpeed, std::sqrt(4000.0 * 4000.0 - 2 * 8000.0 * 100), 1e-9);
	for (int64_t i = 2; i <= 100; ++i)
		ASSERT_GT(b.stepTimeNs(i) - b.stepTimeNs(i - 1), b.stepTimeNs(i - 1) - b.stepTimeNs(i - 2));
	/* from rest it is planMove */
	EXPECT_EQ(planMoveFrom(777, 0.0, l).durationNs, planMove(777, l).durationNs);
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

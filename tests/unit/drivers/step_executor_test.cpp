#include <cerrno>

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
	EXPECT_EQ(executeSchedule(s, out, clock, stop, {}, stats), -ECANCELED);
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

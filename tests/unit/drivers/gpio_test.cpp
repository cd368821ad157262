#include <cerrno>
#include <numbers>

#include <gtest/gtest.h>

#include "fake_gpio_chip.h"
#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/gpiod/gpio_button.h"
#include "relicscan/drivers/gpiod/gpio_status_led.h"
#include "relicscan/drivers/gpiod/gpio_turntable.h"

using namespace relicscan::drivers;
using namespace relicscan::drivers::test;

namespace {

constexpr double kPi = std::numbers::pi;

TurntableConfig tableConfig()
{
	TurntableConfig c;
	c.device = "gpiod:/dev/gpiochip0";
	c.stepper.fullStepsPerRev = 200;
	c.stepper.microsteps = 8;
	c.stepper.gearRatio = 3.0; // 4800 microsteps per revolution
	c.stepper.maxSpeedDegS = 90.0;
	c.stepper.accelDegS2 = 180.0;
	c.stepper.homeSpeedDegS = 30.0;
	c.stepper.homeTimeoutS = 20.0;
	c.stepper.homeMaxTravelDeg = 400.0;
	c.step = {17};
	c.dir = {27, true};
	c.enable = {22, true};
	c.home = {23, true, GpioBias::PullUp};
	return c;
}

struct Rig {
	std::shared_ptr<FakeGpioState> state = std::make_shared<FakeGpioState>();
	std::unique_ptr<GpioTurntable> table;

	int make(const TurntableConfig &c, std::string *why = nullptr)
	{
		state->stepOffset = c.step.offset;
		state->homeOffset = c.home.offset;
		auto t = GpioTurntable::create(c, std::make_unique<FakeGpioChip>(state),
					       std::make_unique<SharedClock>(state->clock));
		if (!t) {
			if (why)
				*why = t.message();
			return t.error();
		}
		table = std::move(t.value());
		return 0;
	}
	FakeLineState &line(int offset) { return *state->byOffset(offset); }
};

} // namespace

TEST(GpioTurntable, RequestsItsLines)
{
	Rig rig;
	ASSERT_EQ(rig.make(tableConfig()), 0);
	ASSERT_EQ(rig.state->byHandle.size(), 4u);
	EXPECT_TRUE(rig.line(17).output);
	EXPECT_FALSE(rig.line(17).config.activeLow);
	EXPECT_TRUE(rig.line(27).config.activeLow);
	EXPECT_TRUE(rig.line(22).output);
	EXPECT_FALSE(rig.line(22).value); // motor unpowered until enable()
	EXPECT_FALSE(rig.line(23).output);
	EXPECT_TRUE(rig.line(23).edges);
	EXPECT_EQ(rig.line(23).config.bias, GpioBias::PullUp);
	EXPECT_EQ(rig.table->microstepsPerRevolution(), 4800);

	ASSERT_EQ(rig.table->enable(true), 0);
	EXPECT_TRUE(rig.line(22).value);
	rig.table.reset();
	EXPECT_EQ(rig.state->released, 4); // and enable went inactive first
	EXPECT_EQ(rig.state->byHandle.size(), 0u);
}

TEST(GpioTurntable, RequestErrorsSayWhich)
{
	Rig rig;
	rig.state->busyOffsets = {27};
	std::string why;
	EXPECT_EQ(rig.make(tableConfig(), &why), -EBUSY);
	EXPECT_NE(why.find("dir line 27"), std::string::npos) << why;
	EXPECT_NE(why.find("gpioinfo"), std::string::npos) << why;

	TurntableConfig c = tableConfig();
	c.home.offset = 17;
	Rig r2;
	EXPECT_EQ(r2.make(c, &why), -EINVAL);
	EXPECT_NE(why.find("different lines"), std::string::npos) << why;

	c = tableConfig();
	c.enable.offset = 60;
	Rig r3;
	EXPECT_EQ(r3.make(c, &why), -EINVAL);
	EXPECT_NE(why.find("beyond"), std::string::npos) << why;

	c = tableConfig();
	c.dir.offset = -1;
	Rig r4;
	EXPECT_EQ(r4.make(c), -EINVAL);

	Rig r5;
	r5.state->gone = true;
	EXPECT_EQ(r5.make(tableConfig()), -ENODEV);
}

TEST(GpioTurntable, QuarterTurnIsExactPulsesWithPlannedTiming)
{
	Rig rig;
	ASSERT_EQ(rig.make(tableConfig()), 0);
	ASSERT_EQ(rig.table->enable(true), 0);
	ASSERT_EQ(rig.table->rotateBy(kPi / 2), 0);
	EXPECT_EQ(rig.line(17).rises, 1200);
	EXPECT_EQ(rig.table->positionMicrosteps(), 1200);
	/* DIR is written as logical forward = active; its active-low flag is the chip's business */
	ASSERT_FALSE(rig.line(27).writes.empty());
	EXPECT_TRUE(rig.line(27).writes.back().second);
	/* pulses of stepPulseNs high, at the planned spacing */
	const auto &w = rig.line(17).writes;
	ASSERT_EQ(w.size(), 2400u);
	EXPECT_EQ(w[1].first - w[0].first, 2000);
	const StepSchedule s = planMove(1200, stepperLimits(tableConfig().stepper));
	EXPECT_EQ(w[2 * 600].first - w[2 * 599].first, s.stepTimeNs(601) - s.stepTimeNs(600));
	EXPECT_EQ(rig.table->lastMoveStats().steps, 1200);
	EXPECT_EQ(rig.table->lastMoveStats().lateSteps, 0);

	ASSERT_EQ(rig.table->rotateBy(-kPi), 0);
	EXPECT_EQ(rig.line(17).rises, 1200 + 2400);
	EXPECT_FALSE(rig.line(27).writes.back().second);
	EXPECT_EQ(rig.table->positionMicrosteps(), -1200);
}

TEST(GpioTurntable, HundredRevolutionsNoDrift)
{
	Rig rig;
	ASSERT_EQ(rig.make(tableConfig()), 0);
	ASSERT_EQ(rig.table->enable(true), 0);
	for (int i = 0; i < 100 * 11; ++i)
		ASSERT_EQ(rig.table->rotateBy(2 * kPi / 11), 0);
	EXPECT_EQ(rig.line(17).rises, 100 * 4800);
	EXPECT_EQ(rig.table->positionMicrosteps(), 100 * 4800);
}

TEST(GpioTurntable, LineFailureMidMoveKeepsTheCount)
{
	Rig rig;
	ASSERT_EQ(rig.make(tableConfig()), 0);
	ASSERT_EQ(rig.table->enable(true), 0);
	rig.state->failWritesAfter = rig.state->writes + 1 + 2 * 300; // DIR + 300 full pulses
	EXPECT_EQ(rig.table->rotateBy(kPi), -EIO);
	EXPECT_EQ(rig.table->positionMicrosteps(), 300);
	EXPECT_NE(rig.table->lastError().find("after 300"), std::string::npos) << rig.table->lastError();
}

TEST(GpioTurntable, HomesOnTheSwitch)
{
	Rig rig;
	TurntableConfig c = tableConfig();
	c.stepper.homeOffsetDeg = 12.0;
	ASSERT_EQ(rig.make(c), 0);
	rig.state->homeAfterSteps = 3000;
	ASSERT_EQ(rig.table->enable(true), 0);
	ASSERT_EQ(rig.table->home(), 0);
	EXPECT_TRUE(rig.table->homed());
	EXPECT_EQ(rig.line(17).rises, 3000);
	EXPECT_EQ(rig.table->positionMicrosteps(), 160); // 12 degrees of 4800 per 360
	ASSERT_EQ(rig.table->rotateTo(0.0), 0);
	EXPECT_EQ(rig.table->positionMicrosteps(), 0);
}

TEST(GpioTurntable, BacksOffASwitchAlreadyActive)
{
	Rig rig;
	rig.state->homeInitiallyActive = true;
	rig.state->homeReleaseAfterSteps = 40;
	rig.state->homeAfterSteps = 40 + 500;
	ASSERT_EQ(rig.make(tableConfig()), 0);
	ASSERT_EQ(rig.table->enable(true), 0);
	ASSERT_EQ(rig.table->home(), 0);
	EXPECT_EQ(rig.line(17).rises, 540);
	const auto &dir = rig.line(27).writes;
	ASSERT_EQ(dir.size(), 2u);
	EXPECT_FALSE(dir[0].second); // away first
	EXPECT_TRUE(dir[1].second);
}

TEST(GpioTurntable, StalledTableTimesOut)
{
	Rig rig;
	TurntableConfig c = tableConfig();
	c.stepper.homeTimeoutS = 5.0; // 400 degrees at 30 deg/s would take 13 s
	ASSERT_EQ(rig.make(c), 0);
	ASSERT_EQ(rig.table->enable(true), 0);
	const int64_t t0 = rig.state->clock->nowNs();
	EXPECT_EQ(rig.table->home(), -ETIMEDOUT);
	EXPECT_FALSE(rig.table->homed());
	EXPECT_LE(rig.state->clock->nowNs() - t0, 5'000'100'000);
	EXPECT_NE(rig.table->lastError().find("stalled"), std::string::npos);
	/* the steps made while seeking are still counted */
	EXPECT_EQ(rig.table->positionMicrosteps(), rig.line(17).rises);
}

TEST(GpioTurntable, NoSwitchWithinTheTravel)
{
	Rig rig;
	ASSERT_EQ(rig.make(tableConfig()), 0);
	ASSERT_EQ(rig.table->enable(true), 0);
	EXPECT_EQ(rig.table->home(), -EIO);
	EXPECT_EQ(rig.line(17).rises, 400 * 4800 / 360);
	EXPECT_NE(rig.table->lastError().find("not found within 400"), std::string::npos);
}

TEST(GpioTurntable, StopBeforeAMoveIsNotLost)
{
	Rig rig;
	ASSERT_EQ(rig.make(tableConfig()), 0);
	ASSERT_EQ(rig.table->enable(true), 0);
	ASSERT_EQ(rig.table->stop(), 0); // e.g. the abort came while the station was grabbing
	EXPECT_TRUE(rig.table->stopPending());
	EXPECT_EQ(rig.table->rotateBy(kPi / 2), -ECANCELED);
	EXPECT_EQ(rig.line(17).rises, 0);
	EXPECT_EQ(rig.table->positionMicrosteps(), 0);
	EXPECT_FALSE(rig.table->stopPending()); // answered
	ASSERT_EQ(rig.table->rotateBy(kPi / 2), 0);
	EXPECT_EQ(rig.line(17).rises, 1200);
}

TEST(GpioTurntable, StopBetweenBackOffAndSeekIsNotLost)
{
	Rig rig;
	rig.state->homeInitiallyActive = true;
	rig.state->homeReleaseAfterSteps = 40;
	rig.state->homeAfterSteps = 40 + 500;
	ASSERT_EQ(rig.make(tableConfig()), 0);
	ASSERT_EQ(rig.table->enable(true), 0);
	/* the stop comes on the step that releases the switch: the back-off ends "home reached" */
	rig.state->onPulse = [&](int64_t pulses) {
		if (pulses == 40)
			(void)rig.table->stop();
	};
	EXPECT_EQ(rig.table->home(), -ECANCELED);
	EXPECT_EQ(rig.line(17).rises, 40); // the seek never started
	EXPECT_FALSE(rig.table->homed());
	EXPECT_EQ(rig.table->positionMicrosteps(), -40);
	EXPECT_FALSE(rig.table->stopPending());
}

TEST(GpioTurntable, StopDuringAMoveBrakes)
{
	Rig rig;
	ASSERT_EQ(rig.make(tableConfig()), 0);
	ASSERT_EQ(rig.table->enable(true), 0);
	rig.state->onPulse = [&](int64_t pulses) {
		if (pulses == 2000)
			(void)rig.table->stop();
	};
	/* 90 deg/s = 1200 steps/s, 180 deg/s^2 = 2400 steps/s^2: braking takes 300 steps */
	EXPECT_EQ(rig.table->rotateBy(2 * kPi), -ECANCELED);
	EXPECT_EQ(rig.line(17).rises, 2300);
	EXPECT_EQ(rig.table->positionMicrosteps(), 2300);
	EXPECT_NE(rig.table->lastError().find("stopped after 2300"), std::string::npos) << rig.table->lastError();
}

TEST(GpioTurntable, TooLateAStepFailsAndUnhomes)
{
	Rig rig;
	ASSERT_EQ(rig.make(tableConfig()), 0);
	ASSERT_EQ(rig.table->enable(true), 0);
	rig.state->homeAfterSteps = 100;
	ASSERT_EQ(rig.table->home(), 0);
	ASSERT_TRUE(rig.table->homed());
	const int64_t before = rig.line(17).rises;
	/* sleeps alternate: step k's due time, then its pulse: the (2k-1)th is step k's */
	rig.state->clock->lateOnce(2 * 600 - 1, 30'000'000);
	EXPECT_EQ(rig.table->rotateBy(kPi), -ETIME);
	EXPECT_EQ(rig.line(17).rises - before, 599);
	EXPECT_FALSE(rig.table->homed());
	EXPECT_NE(rig.table->lastError().find("timer too close"), std::string::npos) << rig.table->lastError();
	EXPECT_NE(rig.table->lastError().find("step 600 went out 30.0 ms late"), std::string::npos)
		<< rig.table->lastError();
}

TEST(GpioButton, EdgesBecomeEvents)
{
	auto state = std::make_shared<FakeGpioState>();
	ButtonConfig c;
	c.line = {5, true, GpioBias::PullUp};
	auto made = GpioButton::create(c, std::make_unique<FakeGpioChip>(state),
				       std::make_unique<SharedClock>(state->clock));
	ASSERT_TRUE(made.ok()) << made.message();
	auto &button = *made.value();
	FakeLineState &line = *state->byOffset(5);
	EXPECT_TRUE(line.edges);
	EXPECT_TRUE(line.config.activeLow);

	const int64_t t = state->clock->nowNs();
	const int64_t ms = kNsPerMs;
	line.pending = {{true, t + 100 * ms}, {false, t + 102 * ms}, {true, t + 103 * ms},
			{false, t + 400 * ms}, {true, t + 1000 * ms}};
	ButtonEvent e;
	ASSERT_EQ(button.waitEvent(10 * kNsPerS, e), 0);
	EXPECT_EQ(e.type, ButtonEventType::Press);
	EXPECT_EQ(e.timestampNs, t + 103 * ms);
	EXPECT_EQ(state->clock->nowNs(), t + 420 * ms); // returned when the release settled

	/* held from 1000 ms: a long press 1500 ms later */
	ASSERT_EQ(button.waitEvent(10 * kNsPerS, e), 0);
	EXPECT_EQ(e.type, ButtonEventType::LongPress);
	EXPECT_EQ(state->clock->nowNs(), t + 2500 * ms);

	EXPECT_EQ(button.waitEvent(3 * kNsPerS, e), -ETIMEDOUT);
	EXPECT_EQ(state->clock->nowNs(), t + 5500 * ms);
	EXPECT_EQ(button.waitEvent(0, e), -ETIMEDOUT);

	state->gone = true;
	EXPECT_EQ(button.waitEvent(0, e), -ENODEV);
}

TEST(GpioButton, ConfigErrors)
{
	auto state = std::make_shared<FakeGpioState>();
	ButtonConfig c;
	EXPECT_EQ(GpioButton::create(c, std::make_unique<FakeGpioChip>(state),
				     std::make_unique<SharedClock>(state->clock))
			  .error(),
		  -EINVAL);
	c.line = {5};
	c.longPressMs = 10;
	EXPECT_EQ(GpioButton::create(c, std::make_unique<FakeGpioChip>(state),
				     std::make_unique<SharedClock>(state->clock))
			  .error(),
		  -EINVAL);
	c.longPressMs = 1500;
	state->busyOffsets = {5};
	auto busy = GpioButton::create(c, std::make_unique<FakeGpioChip>(state),
				       std::make_unique<SharedClock>(state->clock));
	EXPECT_EQ(busy.error(), -EBUSY);
	EXPECT_NE(busy.message().find("button line 5"), std::string::npos);
}

TEST(GpioStatusLed, FirstLevelWrittenAtOnce)
{
	auto state = std::make_shared<FakeGpioState>();
	StatusLedConfig c;
	c.line = {26};
	auto made = GpioStatusLed::create(c, std::make_unique<FakeGpioChip>(state));
	ASSERT_TRUE(made.ok()) << made.message();
	auto &led = *made.value();
	ASSERT_EQ(led.set(LedPattern::On), 0);
	EXPECT_TRUE(led.level());
	ASSERT_EQ(led.set(LedPattern::Off), 0);
	EXPECT_FALSE(led.level());
	ASSERT_EQ(led.showError(2), 0);
	EXPECT_TRUE(led.level()); // the first blink starts now
	state->failWritesAfter = state->writes;
	EXPECT_EQ(led.set(LedPattern::Off), -EIO);
	EXPECT_EQ(led.pattern(), LedPattern::ErrorCode); // unchanged on failure
	state->failWritesAfter = -1;
	made.value().reset();
	EXPECT_EQ(state->released, 1);
}

TEST(LedPatterns, NextChange)
{
	const int64_t ms = kNsPerMs;
	EXPECT_EQ(ledNextChangeNs(LedPattern::On, 0, 0), -1);
	EXPECT_EQ(ledNextChangeNs(LedPattern::SlowBlink, 0, 0), 500 * ms);
	EXPECT_EQ(ledNextChangeNs(LedPattern::SlowBlink, 0, 500 * ms), 1000 * ms);
	EXPECT_EQ(ledNextChangeNs(LedPattern::FastBlink, 0, 1130 * ms), 1250 * ms);
	/* code 2: on 0-250, off 250-500, on 500-750, off 750-2250 */
	EXPECT_EQ(ledNextChangeNs(LedPattern::ErrorCode, 2, 600 * ms), 750 * ms);
	EXPECT_EQ(ledNextChangeNs(LedPattern::ErrorCode, 2, 800 * ms), 2250 * ms);
	/* every change it names is a change of level */
	int64_t t = 0;
	for (int i = 0; i < 40; ++i) {
		const int64_t n = ledNextChangeNs(LedPattern::ErrorCode, 3, t);
		ASSERT_GT(n, t);
		ASSERT_NE(ledLevelAt(LedPattern::ErrorCode, 3, n - 1), ledLevelAt(LedPattern::ErrorCode, 3, n));
		t = n;
	}
}

#include <cerrno>
#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "relicscan/drivers/mock/mock_turntable.h"

using namespace relicscan::drivers;

namespace {

constexpr double kPi = std::numbers::pi;

StepperConfig geared()
{
	StepperConfig s;
	s.fullStepsPerRev = 200;
	s.microsteps = 16;
	s.gearRatio = 4.5; // 14400 microsteps per table revolution
	return s;
}

} // namespace

TEST(TurntableBookkeeping, MicrostepsPerRevolution)
{
	EXPECT_EQ(geared().microstepsPerRevolution(), 14400);
	EXPECT_TRUE(geared().validate().empty());
	StepperConfig s = geared();
	s.gearRatio = 3.3333;
	EXPECT_FALSE(s.validate().empty());
	s = geared();
	s.homeSpeedDegS = s.maxSpeedDegS * 2;
	EXPECT_FALSE(s.validate().empty());
}

TEST(TurntableBookkeeping, NoDriftOverAHundredRevolutions)
{
	MockTurntable t(geared());
	ASSERT_EQ(t.enable(true), 0);
	/* 7 views a revolution: 14400 / 7 is not whole, each move is 2057 or 2058 microsteps. */
	for (int i = 0; i < 700; ++i)
		ASSERT_EQ(t.rotateBy(2.0 * kPi / 7.0), 0);
	EXPECT_EQ(t.positionMicrosteps(), 100 * 14400);
	EXPECT_EQ(t.travelledMicrosteps(), 100 * 14400);
	/* and back with a different step: 13 per revolution */
	for (int i = 0; i < 1300; ++i)
		ASSERT_EQ(t.rotateBy(-2.0 * kPi / 13.0), 0);
	EXPECT_EQ(t.positionMicrosteps(), 0);
	EXPECT_EQ(t.travelledMicrosteps(), 200 * 14400);
}

TEST(TurntableBookkeeping, MovesAreRoundedAroundTheTarget)
{
	MockTurntable t(geared());
	ASSERT_EQ(t.enable(true), 0);
	for (int i = 0; i < 7; ++i)
		ASSERT_EQ(t.rotateBy(2.0 * kPi / 7.0), 0);
	/* target k*14400/7 rounded: 2057, 4114, 6171, 8229, 10286, 12343, 14400 */
	std::vector<std::string> expected = {"enable 1", "move 2057", "move 2057", "move 2057",
					     "move 2058", "move 2057", "move 2057", "move 2057"};
	EXPECT_EQ(t.recorder().callNames(), expected);
}

TEST(TurntableBookkeeping, RotateToIsAbsoluteAndUnwrapped)
{
	MockTurntable t(geared());
	ASSERT_EQ(t.enable(true), 0);
	ASSERT_EQ(t.rotateTo(kPi / 2), 0);
	EXPECT_EQ(t.positionMicrosteps(), 3600);
	ASSERT_EQ(t.rotateTo(4 * kPi), 0);
	EXPECT_EQ(t.positionMicrosteps(), 28800);
	ASSERT_EQ(t.rotateTo(4 * kPi), 0); // already there: no move
	EXPECT_EQ(t.recorder().callCount(), 3u);
	ASSERT_EQ(t.rotateTo(-kPi), 0);
	EXPECT_EQ(t.positionMicrosteps(), -7200);
	EXPECT_NEAR(t.positionRad(), -kPi, 1e-12);
}

TEST(TurntableBookkeeping, RefusesWhenDisabledOrNonsense)
{
	MockTurntable t(geared());
	EXPECT_EQ(t.rotateBy(1.0), -EPERM);
	EXPECT_EQ(t.home(), -EPERM);
	ASSERT_EQ(t.enable(true), 0);
	EXPECT_EQ(t.rotateBy(std::nan("")), -EINVAL);
	EXPECT_EQ(t.rotateTo(INFINITY), -EINVAL);
	EXPECT_EQ(t.rotateTo(1e7), -ERANGE);
	EXPECT_EQ(t.positionMicrosteps(), 0);
	EXPECT_EQ(t.recorder().callCount(), 1u); // only the enable reached the hooks
}

TEST(TurntableBookkeeping, PartialMoveKeepsTheTruePosition)
{
	MockTurntable t(geared());
	ASSERT_EQ(t.enable(true), 0);
	t.failNextMoveAfter(1000);
	EXPECT_EQ(t.rotateBy(kPi), -EIO); // asked 7200
	EXPECT_EQ(t.positionMicrosteps(), 1000);
	/* the next relative move starts from where the table really is */
	ASSERT_EQ(t.rotateBy(kPi), 0);
	EXPECT_EQ(t.positionMicrosteps(), 8200);
	EXPECT_FALSE(t.lastError().empty());
}

TEST(TurntableBookkeeping, HomingSetsTheOffset)
{
	StepperConfig s = geared();
	s.homeOffsetDeg = 90.0;
	MockTurntable t(s);
	ASSERT_EQ(t.enable(true), 0);
	ASSERT_EQ(t.rotateBy(1.0), 0);
	ASSERT_EQ(t.home(), 0);
	EXPECT_TRUE(t.homed());
	EXPECT_EQ(t.positionMicrosteps(), 3600);
	ASSERT_EQ(t.rotateTo(0.0), 0);
	EXPECT_EQ(t.positionMicrosteps(), 0);
	EXPECT_EQ(t.recorder().callNames().back(), "move -3600");
}

TEST(TurntableFaults, StalledTableNeverHomes)
{
	MockFaults f;
	f.stall = true;
	MockTurntable t(geared(), f);
	ASSERT_EQ(t.enable(true), 0);
	EXPECT_EQ(t.home(), -ETIMEDOUT);
	EXPECT_FALSE(t.homed());
	EXPECT_NE(t.lastError().find("stalled"), std::string::npos) << t.lastError();
}

TEST(TurntableFaults, FailAfterN)
{
	MockFaults f;
	f.failAfter = 3; // enable + 2 moves succeed
	MockTurntable t(geared(), f);
	ASSERT_EQ(t.enable(true), 0);
	EXPECT_EQ(t.rotateBy(0.1), 0);
	EXPECT_EQ(t.rotateBy(0.1), 0);
	const int64_t before = t.positionMicrosteps();
	EXPECT_EQ(t.rotateBy(0.1), -EIO);
	EXPECT_EQ(t.rotateBy(0.1), -EIO);
	EXPECT_EQ(t.positionMicrosteps(), before);
	EXPECT_EQ(before, 2 * 229); // 0.1 rad = 229.18 microsteps; targets 229, 458
}

TEST(TurntableBookkeeping, AStopIsAnsweredOnce)
{
	MockTurntable t(geared());
	ASSERT_EQ(t.enable(true), 0);
	ASSERT_EQ(t.stop(), 0);
	ASSERT_EQ(t.stop(), 0); // twice before anything moves: still one answer
	EXPECT_EQ(t.rotateBy(kPi), -ECANCELED);
	EXPECT_EQ(t.positionMicrosteps(), 0);
	EXPECT_EQ(t.home(), 0); // answered: homing runs
	ASSERT_EQ(t.rotateBy(kPi), 0);
	EXPECT_EQ(t.positionMicrosteps(), 7200);
	std::vector<std::string> expected = {"enable 1", "stop", "stop", "home", "move 7200"};
	EXPECT_EQ(t.recorder().callNames(), expected);
	/* a stop while idle, then the motor switched off: nothing is left to stop */
	ASSERT_EQ(t.stop(), 0);
	ASSERT_EQ(t.enable(false), 0);
	ASSERT_EQ(t.enable(true), 0);
	EXPECT_EQ(t.rotateBy(kPi), 0);
}

#include <cerrno>
#include <thread>

#include <gtest/gtest.h>

#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/mock/mock_button.h"
#include "relicscan/drivers/mock/mock_camera.h"
#include "relicscan/drivers/mock/mock_projector.h"
#include "relicscan/drivers/mock/mock_status_led.h"

using namespace relicscan::drivers;

TEST(LedPatterns, CyclesHaveTheStatedTiming)
{
	auto slow = ledCycle(LedPattern::SlowBlink);
	ASSERT_EQ(slow.size(), 2u);
	EXPECT_TRUE(slow[0].on);
	EXPECT_EQ(slow[0].durationNs, 500 * kNsPerMs);
	EXPECT_EQ(slow[1].durationNs, 500 * kNsPerMs);
	auto fast = ledCycle(LedPattern::FastBlink);
	EXPECT_EQ(fast[0].durationNs + fast[1].durationNs, 250 * kNsPerMs);

	auto err = ledCycle(LedPattern::ErrorCode, 3);
	ASSERT_EQ(err.size(), 6u);
	int ons = 0;
	int64_t period = 0;
	for (const auto &p : err) {
		ons += p.on;
		period += p.durationNs;
	}
	EXPECT_EQ(ons, 3);
	EXPECT_EQ(period, 5 * 250 * kNsPerMs + 1500 * kNsPerMs);
	EXPECT_EQ(err.back().durationNs, 1500 * kNsPerMs);
}

TEST(LedPatterns, LevelAtCountsBlinks)
{
	/* Sampling every 10 ms over one 2.75 s cycle of code 3: three rising edges. */
	int rises = 0;
	bool prev = false;
	for (int64_t t = 0; t < 2750 * kNsPerMs; t += 10 * kNsPerMs) {
		bool level = ledLevelAt(LedPattern::ErrorCode, 3, t);
		rises += level && !prev;
		prev = level;
	}
	EXPECT_EQ(rises, 3);
	EXPECT_TRUE(ledLevelAt(LedPattern::SlowBlink, 0, 0));
	EXPECT_FALSE(ledLevelAt(LedPattern::SlowBlink, 0, 500 * kNsPerMs));
	EXPECT_TRUE(ledLevelAt(LedPattern::SlowBlink, 0, 100 * kNsPerS)); // repeats
	EXPECT_FALSE(ledLevelAt(LedPattern::ErrorCode, 2, 1250 * kNsPerMs)); // in the long pause
	EXPECT_TRUE(ledLevelAt(LedPattern::ErrorCode, 2, 2250 * kNsPerMs));  // next cycle began
}

TEST(MockStatusLed, RecordsAndValidates)
{
	MockStatusLed led;
	EXPECT_EQ(led.set(LedPattern::SlowBlink), 0);
	EXPECT_EQ(led.showError(4), 0);
	EXPECT_EQ(led.errorCode(), 4u);
	EXPECT_EQ(led.set(LedPattern::ErrorCode), -EINVAL);
	EXPECT_EQ(led.showError(0), -EINVAL);
	EXPECT_EQ(led.showError(16), -EINVAL);
	EXPECT_EQ(led.pattern(), LedPattern::ErrorCode);
	std::vector<std::string> expected = {"slow-blink", "error-code 4"};
	EXPECT_EQ(led.recorder().callNames(), expected);
}

TEST(MockButton, EventsFromAnotherThread)
{
	MockButton button;
	ButtonEvent e;
	EXPECT_EQ(button.waitEvent(0, e), -ETIMEDOUT);
	std::thread t([&] { button.push({ButtonEventType::LongPress, 42}); });
	ASSERT_EQ(button.waitEvent(-1, e), 0);
	t.join();
	EXPECT_EQ(e.type, ButtonEventType::LongPress);
	EXPECT_EQ(e.timestampNs, 42);
}

TEST(MockCamera, FramesAreFreshAndCounted)
{
	MockCamera cam;
	EXPECT_EQ(cam.start(), -EPERM);
	ASSERT_EQ(cam.open({640, 480, PixelFormat::Rgb8, 30}), 0);
	Frame f;
	EXPECT_EQ(cam.grab(0, 0, f), -EPERM); // not started
	ASSERT_EQ(cam.start(), 0);
	const int64_t later = monotonicNowNs() + 5 * kNsPerS;
	ASSERT_EQ(cam.grab(later, kNsPerS, f), 0);
	EXPECT_GE(f.timestampNs, later);
	EXPECT_EQ(f.width, 640u);
	EXPECT_EQ(f.stride, 640u * 3);
	EXPECT_EQ(f.data.size(), 640u * 480 * 3);
	Frame g;
	ASSERT_EQ(cam.grab(0, kNsPerS, g), 0);
	EXPECT_EQ(g.sequence, f.sequence + 1);
	EXPECT_GT(g.timestampNs, f.timestampNs);
	EXPECT_EQ(cam.grab(0, -1, g), -EINVAL);
}

TEST(MockCamera, ControlsAndFaults)
{
	MockFaults faults;
	faults.failAfter = 3; // open, controls, start
	MockCamera cam(faults);
	ASSERT_EQ(cam.open({}), 0);
	CameraControls c;
	c.exposureUs = 8000;
	c.analogueGain = 2.0;
	ASSERT_EQ(cam.setControls(c), 0);
	EXPECT_EQ(cam.controls().autoExposure, std::optional<bool>(false));
	c.analogueGain = 0.5;
	EXPECT_EQ(cam.setControls(c), -EINVAL); // refused before the hook: not counted
	ASSERT_EQ(cam.start(), 0);
	Frame f;
	EXPECT_EQ(cam.grab(0, kNsPerS, f), -EIO);

	faults = {};
	faults.gone = true;
	cam.recorder().setFaults(faults);
	EXPECT_EQ(cam.grab(0, kNsPerS, f), -ENODEV);
	EXPECT_NE(cam.lastError().find("gone"), std::string::npos);

	faults = {};
	faults.timeout = true;
	cam.recorder().setFaults(faults);
	EXPECT_EQ(cam.grab(0, kNsPerS, f), -ETIMEDOUT);
	cam.close();
	EXPECT_FALSE(cam.isOpen());
	EXPECT_FALSE(cam.isStreaming());
}

TEST(MockProjector, ShowsAndValidates)
{
	MockProjector p({800, 600, 60, "800x600"});
	int64_t at = 0;
	std::vector<uint8_t> px(4 * 2 * 3, 7);
	ImageView img{4, 2, PixelFormat::Rgb8, 12, px.data()};
	EXPECT_EQ(p.show(img, at), -EPERM);
	ASSERT_EQ(p.open(), 0);
	EXPECT_EQ(p.mode().width, 800u);
	const int64_t before = monotonicNowNs();
	ASSERT_EQ(p.show(img, at), 0);
	EXPECT_GE(at, before);
	EXPECT_EQ(p.lastImage().data, px);

	ImageView bad = img;
	bad.stride = 11;
	EXPECT_EQ(p.show(bad, at), -EINVAL);
	bad = img;
	bad.format = PixelFormat::Grey16;
	EXPECT_EQ(p.show(bad, at), -EINVAL);
	bad = img;
	bad.data = nullptr;
	EXPECT_EQ(p.show(bad, at), -EINVAL);

	ASSERT_EQ(p.blank(at), 0);
	EXPECT_EQ(p.lastImage().width, 800u);
	EXPECT_EQ(p.lastImage().data, std::vector<uint8_t>(800 * 600, 0));
	EXPECT_EQ(p.shownCount(), 2u);
	EXPECT_EQ(p.open(), -EBUSY);
}

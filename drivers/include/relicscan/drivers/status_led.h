#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "relicscan/drivers/device.h"
#include "relicscan/drivers/gpio_line.h"

namespace relicscan::drivers {

struct StatusLedConfig {
	std::string device = "mock"; // "gpiod:/dev/gpiochip0", "sim", "mock[:faults]"
	GpioLineConfig line;
};

enum class LedPattern {
	Off,
	On,
	SlowBlink, // 1 Hz, half on: busy (scanning)
	FastBlink, // 4 Hz, half on: attention (place the relic, press the button)
	ErrorCode, // n short blinks, then a pause, repeated
};

const char *ledPatternName(LedPattern pattern);

/* One phase of a pattern's cycle: the LED level for a duration. */
struct LedPhase {
	bool on = false;
	int64_t durationNs = 0;
};

constexpr unsigned kMaxLedErrorCode = 15;

/*
 * The cycle a pattern repeats, as phases (a pure function: the real driver plays it on a thread,
 * tests read it). Off and On are one phase of 1 s. ErrorCode: code x (250 ms on, 250 ms off),
 * the last off stretched to 1.5 s.
 */
std::vector<LedPhase> ledCycle(LedPattern pattern, unsigned errorCode = 0);

/* The level of a pattern at a time since it started (cycle repeated). */
bool ledLevelAt(LedPattern pattern, unsigned errorCode, int64_t sinceStartNs);

/* When, after sinceStartNs, the level next changes (as a time since the start); -1: never. */
int64_t ledNextChangeNs(LedPattern pattern, unsigned errorCode, int64_t sinceStartNs);

/* The station's status LED. */
class StatusLed : public Device
{
public:
	DeviceKind kind() const override { return DeviceKind::StatusLed; }

	/* Off, On, SlowBlink, FastBlink (ErrorCode goes through showError()). */
	[[nodiscard]] int set(LedPattern pattern);
	/* Blinks code (1..kMaxLedErrorCode) times, pauses, repeats. */
	[[nodiscard]] int showError(unsigned code);

	LedPattern pattern() const { return pattern_; }
	unsigned errorCode() const { return errorCode_; }

protected:
	virtual int doSet(LedPattern pattern, unsigned errorCode) = 0;

private:
	LedPattern pattern_ = LedPattern::Off;
	unsigned errorCode_ = 0;
};

} // namespace relicscan::drivers

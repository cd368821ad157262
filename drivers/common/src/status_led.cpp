#include "relicscan/drivers/status_led.h"

#include <cerrno>

#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

const char *ledPatternName(LedPattern pattern)
{
	switch (pattern) {
	case LedPattern::Off:
		return "off";
	case LedPattern::On:
		return "on";
	case LedPattern::SlowBlink:
		return "slow-blink";
	case LedPattern::FastBlink:
		return "fast-blink";
	case LedPattern::ErrorCode:
		return "error-code";
	}
	return "?";
}

std::vector<LedPhase> ledCycle(LedPattern pattern, unsigned errorCode)
{
	switch (pattern) {
	case LedPattern::Off:
		return {{false, kNsPerS}};
	case LedPattern::On:
		return {{true, kNsPerS}};
	case LedPattern::SlowBlink:
		return {{true, 500 * kNsPerMs}, {false, 500 * kNsPerMs}};
	case LedPattern::FastBlink:
		return {{true, 125 * kNsPerMs}, {false, 125 * kNsPerMs}};
	case LedPattern::ErrorCode: {
		if (errorCode == 0)
			return {{false, kNsPerS}};
		std::vector<LedPhase> phases;
		for (unsigned i = 0; i < errorCode; ++i) {
			phases.push_back({true, 250 * kNsPerMs});
			phases.push_back({false, 250 * kNsPerMs});
		}
		phases.back().durationNs = 1500 * kNsPerMs;
		return phases;
	}
	}
	return {{false, kNsPerS}};
}

bool ledLevelAt(LedPattern pattern, unsigned errorCode, int64_t sinceStartNs)
{
	const auto phases = ledCycle(pattern, errorCode);
	int64_t period = 0;
	for (const auto &p : phases)
		period += p.durationNs;
	int64_t t = sinceStartNs % period;
	if (t < 0)
		t += period;
	for (const auto &p : phases) {
		if (t < p.durationNs)
			return p.on;
		t -= p.durationNs;
	}
	return phases.back().on;
}

int64_t ledNextChangeNs(LedPattern pattern, unsigned errorCode, int64_t sinceStartNs)
{
	const auto phases = ledCycle(pattern, errorCode);
	if (phases.size() < 2)
		return -1;
	int64_t period = 0;
	for (const auto &p : phases)
		period += p.durationNs;
	if (sinceStartNs < 0)
		return 0;
	const int64_t cycleStart = sinceStartNs - sinceStartNs % period;
	int64_t t = cycleStart;
	for (size_t i = 0; i < phases.size(); ++i) {
		t += phases[i].durationNs;
		const bool next = phases[(i + 1) % phases.size()].on;
		if (t > sinceStartNs && next != phases[i].on)
			return t;
	}
	return t; /* the cycle's end: its first phase differs from its last */
}

int StatusLed::set(LedPattern pattern)
{
	if (pattern == LedPattern::ErrorCode)
		return fail(-EINVAL, "set: use showError() for error codes");
	int ret = doSet(pattern, 0);
	if (ret < 0)
		return ret;
	pattern_ = pattern;
	errorCode_ = 0;
	return 0;
}

int StatusLed::showError(unsigned code)
{
	if (code == 0 || code > kMaxLedErrorCode)
		return fail(-EINVAL, "showError: code must be in 1.." + std::to_string(kMaxLedErrorCode));
	int ret = doSet(LedPattern::ErrorCode, code);
	if (ret < 0)
		return ret;
	pattern_ = LedPattern::ErrorCode;
	errorCode_ = code;
	return 0;
}

} // namespace relicscan::drivers

#include "relicscan/drivers/mock/mock_turntable.h"

#include <cerrno>
#include <cstdlib>

namespace relicscan::drivers {

MockTurntable::MockTurntable(const StepperConfig &stepper, MockFaults faults)
	: Turntable(stepper), recorder_(faults)
{
}

int MockTurntable::doEnable(bool on)
{
	if (int ret = recorder_.call(on ? "enable 1" : "enable 0"); ret < 0)
		return fail(ret, "enable: injected fault");
	return 0;
}

int MockTurntable::doHome()
{
	if (int ret = recorder_.call("home", true); ret < 0)
		return fail(ret, "home: injected fault");
	if (recorder_.faults().stall)
		return fail(-ETIMEDOUT, "home: switch not reached within " +
						std::to_string(stepperConfig().homeTimeoutS) + " s (stalled)");
	return 0;
}

int MockTurntable::doMove(int64_t microsteps, int64_t &done)
{
	done = 0;
	if (int ret = recorder_.call("move " + std::to_string(microsteps)); ret < 0)
		return fail(ret, "move: injected fault");
	if (partialMove_ >= 0) {
		const int64_t n = std::min<int64_t>(partialMove_, std::llabs(microsteps));
		done = microsteps < 0 ? -n : n;
		travelled_ += n;
		partialMove_ = -1;
		return fail(-EIO, "move: injected missed steps after " + std::to_string(n));
	}
	done = microsteps;
	travelled_ += std::llabs(microsteps);
	return 0;
}

void MockTurntable::doStop()
{
	recorder_.call("stop");
}

} // namespace relicscan::drivers

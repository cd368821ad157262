#include "relicscan/drivers/mock/mock_status_led.h"

namespace relicscan::drivers {

int MockStatusLed::doSet(LedPattern pattern, unsigned errorCode)
{
	std::string what = ledPatternName(pattern);
	if (pattern == LedPattern::ErrorCode)
		what += " " + std::to_string(errorCode);
	if (int ret = recorder_.call(what); ret < 0)
		return fail(ret, "set: injected fault");
	return 0;
}

} // namespace relicscan::drivers

#include "relicscan/drivers/button.h"

namespace relicscan::drivers {

int Button::waitEvent(int64_t timeoutNs, ButtonEvent &event)
{
	return doWaitEvent(timeoutNs, event);
}

} // namespace relicscan::drivers

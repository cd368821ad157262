#include "relicscan/drivers/mock/mock_button.h"

#include <cerrno>
#include <chrono>

namespace relicscan::drivers {

void MockButton::push(const ButtonEvent &event)
{
	{
		std::lock_guard lock(mutex_);
		events_.push_back(event);
	}
	cv_.notify_all();
}

int MockButton::doWaitEvent(int64_t timeoutNs, ButtonEvent &event)
{
	if (int ret = recorder_.call("wait", true); ret < 0)
		return fail(ret, "waitEvent: injected fault");
	std::unique_lock lock(mutex_);
	auto ready = [&] { return !events_.empty(); };
	if (timeoutNs < 0)
		cv_.wait(lock, ready);
	else if (!cv_.wait_for(lock, std::chrono::nanoseconds(timeoutNs), ready))
		return -ETIMEDOUT;
	event = events_.front();
	events_.pop_front();
	return 0;
}

} // namespace relicscan::drivers

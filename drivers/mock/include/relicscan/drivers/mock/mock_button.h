#pragma once

#include <condition_variable>
#include <deque>
#include <mutex>

#include "relicscan/drivers/button.h"
#include "relicscan/drivers/mock/mock_faults.h"

namespace relicscan::drivers {

/* A button whose events a test (or another thread) pushes. */
class MockButton : public Button
{
public:
	explicit MockButton(MockFaults faults = {}) : recorder_(faults) {}

	std::string description() const override { return "mock button"; }

	void push(const ButtonEvent &event);
	MockRecorder &recorder() { return recorder_; }

protected:
	int doWaitEvent(int64_t timeoutNs, ButtonEvent &event) override;

private:
	MockRecorder recorder_;
	std::mutex mutex_;
	std::condition_variable cv_;
	std::deque<ButtonEvent> events_;
};

} // namespace relicscan::drivers

#pragma once

#include "relicscan/drivers/mock/mock_faults.h"
#include "relicscan/drivers/status_led.h"

namespace relicscan::drivers {

/* An LED that records the patterns it was set to ("slow-blink", "error-code 3"). */
class MockStatusLed : public StatusLed
{
public:
	explicit MockStatusLed(MockFaults faults = {}) : recorder_(faults) {}

	std::string description() const override { return "mock status LED"; }
	MockRecorder &recorder() { return recorder_; }

protected:
	int doSet(LedPattern pattern, unsigned errorCode) override;

private:
	MockRecorder recorder_;
};

} // namespace relicscan::drivers

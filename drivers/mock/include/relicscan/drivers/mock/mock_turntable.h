#pragma once

#include <cstdint>

#include "relicscan/drivers/mock/mock_faults.h"
#include "relicscan/drivers/turntable.h"

namespace relicscan::drivers {

/* A turntable that moves instantly and records what it was asked. */
class MockTurntable : public Turntable
{
public:
	explicit MockTurntable(const StepperConfig &stepper = {}, MockFaults faults = {});

	std::string description() const override { return "mock turntable"; }

	MockRecorder &recorder() { return recorder_; }
	/* Sum of |microsteps| moved (wear, and a check that nothing moved twice). */
	int64_t travelledMicrosteps() const { return travelled_; }
	/* The next move stops after this many microsteps and fails with -EIO (a missed step alarm). */
	void failNextMoveAfter(int64_t microsteps) { partialMove_ = microsteps; }

protected:
	int doEnable(bool on) override;
	int doHome() override;
	int doMove(int64_t microsteps, int64_t &done) override;
	void doStop() override;

private:
	MockRecorder recorder_;
	int64_t travelled_ = 0;
	int64_t partialMove_ = -1;
};

} // namespace relicscan::drivers

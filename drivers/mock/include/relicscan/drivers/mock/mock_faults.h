#pragma once

#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

#include "relicscan/drivers/result.h"

namespace relicscan::drivers {

/*
 * Faults a mock injects. From a device string "mock:fail-after=3,gone" or set by a test.
 *   fail-after=N  the first N calls succeed, every later one fails with failError (-EIO)
 *   gone          every call fails with -ENODEV (unplugged)
 *   timeout       every waiting call (grab, waitEvent, show, home) fails with -ETIMEDOUT
 *   stall         the turntable never reaches its home switch (home(): -ETIMEDOUT)
 */
struct MockFaults {
	int failAfter = -1; // < 0: never
	int failError = -EIO;
	bool gone = false;
	bool timeout = false;
	bool stall = false;
};

Result<MockFaults> parseMockFaults(const std::string &target);

/* One recorded call: when, and what ("move 3200", "show 1920x1080 grey8"). */
struct MockCall {
	int64_t timestampNs = 0;
	std::string what;
};

/* What every mock shares: the call record and the fault plan. Thread-safe. */
class MockRecorder
{
public:
	explicit MockRecorder(MockFaults faults = {}) : faults_(faults) {}

	/* Records a call and says whether it fails: 0, or the injected error. */
	int call(std::string what, bool waits = false);

	void setFaults(const MockFaults &faults);
	MockFaults faults() const;

	std::vector<MockCall> calls() const;
	/* Just the what of each call, in order. */
	std::vector<std::string> callNames() const;
	size_t callCount() const;
	void clear();

private:
	mutable std::mutex mutex_;
	MockFaults faults_;
	std::vector<MockCall> calls_;
	int counted_ = 0;
};

} // namespace relicscan::drivers

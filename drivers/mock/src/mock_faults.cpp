#include "relicscan/drivers/mock/mock_faults.h"

#include <cerrno>
#include <charconv>

#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

Result<MockFaults> parseMockFaults(const std::string &target)
{
	MockFaults faults;
	size_t pos = 0;
	while (pos < target.size()) {
		size_t comma = target.find(',', pos);
		if (comma == std::string::npos)
			comma = target.size();
		const std::string item = target.substr(pos, comma - pos);
		pos = comma + 1;
		if (item == "gone") {
			faults.gone = true;
		} else if (item == "timeout") {
			faults.timeout = true;
		} else if (item == "stall") {
			faults.stall = true;
		} else if (item.rfind("fail-after=", 0) == 0) {
			const std::string n = item.substr(11);
			int value = -1;
			auto [end, ec] = std::from_chars(n.data(), n.data() + n.size(), value);
			if (n.empty() || ec != std::errc() || end != n.data() + n.size() || value < 0)
				return Result<MockFaults>::failure(
					-EINVAL, "mock fault '" + item + "': N must be a whole number >= 0");
			faults.failAfter = value;
		} else {
			return Result<MockFaults>::failure(
				-EINVAL, "unknown mock fault '" + item +
						 "' (known: fail-after=N, gone, timeout, stall)");
		}
	}
	return faults;
}

int MockRecorder::call(std::string what, bool waits)
{
	std::lock_guard lock(mutex_);
	calls_.push_back({monotonicNowNs(), std::move(what)});
	if (faults_.gone)
		return -ENODEV;
	if (faults_.failAfter >= 0 && counted_ >= faults_.failAfter)
		return faults_.failError;
	++counted_;
	if (waits && faults_.timeout)
		return -ETIMEDOUT;
	return 0;
}

void MockRecorder::setFaults(const MockFaults &faults)
{
	std::lock_guard lock(mutex_);
	faults_ = faults;
	counted_ = 0;
}

MockFaults MockRecorder::faults() const
{
	std::lock_guard lock(mutex_);
	return faults_;
}

std::vector<MockCall> MockRecorder::calls() const
{
	std::lock_guard lock(mutex_);
	return calls_;
}

std::vector<std::string> MockRecorder::callNames() const
{
	std::lock_guard lock(mutex_);
	std::vector<std::string> names;
	for (const auto &c : calls_)
		names.push_back(c.what);
	return names;
}

size_t MockRecorder::callCount() const
{
	std::lock_guard lock(mutex_);
	return calls_.size();
}

void MockRecorder::clear()
{
	std::lock_guard lock(mutex_);
	calls_.clear();
	counted_ = 0;
}

} // namespace relicscan::drivers

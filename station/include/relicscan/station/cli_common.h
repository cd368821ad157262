#pragma once

#include <chrono>
#include <string>

#include "relicscan/common/status.h"

namespace relicscan::station {

/* Prints "relicscan: <message>" on stderr and returns the status' exit code. */
int reportError(const Status &status);

/* Progress of long stages on stderr, only when stderr is a terminal (and not --quiet). */
class Progress
{
public:
	explicit Progress(bool quiet);
	void stage(const std::string &name);
	void done();

private:
	bool enabled_;
	std::string current_;
	std::chrono::steady_clock::time_point start_;
};

} // namespace relicscan::station

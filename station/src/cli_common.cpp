#include "relicscan/station/cli_common.h"

#include <cstdio>
#include <unistd.h>

namespace relicscan::station {

int reportError(const Status &status)
{
	std::fprintf(stderr, "relicscan: %s\n", status.message().c_str());
	int code = status.exitCode();
	return code == 0 ? 1 : code;
}

Progress::Progress(bool quiet) : enabled_(!quiet && ::isatty(STDERR_FILENO)) {}

void Progress::stage(const std::string &name)
{
	done();
	current_ = name;
	start_ = std::chrono::steady_clock::now();
	if (enabled_)
		std::fprintf(stderr, "\r\033[K%s ...", name.c_str());
}

void Progress::done()
{
	if (!enabled_ || current_.empty())
		return;
	double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_)
			    .count();
	std::fprintf(stderr, "\r\033[K%s %.0f ms\n", current_.c_str(), ms);
	current_.clear();
}

} // namespace relicscan::station

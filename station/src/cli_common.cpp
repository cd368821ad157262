#include "relicscan/station/cli_common.h"

#include <cstdio>
#include <unistd.h>

#include "relicscan/common/log.h"
#include "relicscan/station/commands.h"

namespace relicscan::station {

int runApp(int argc, char **argv, const std::function<void(CLI::App &, int &)> &addCommands)
{
	CLI::App app{kAppSummary};
	app.require_subcommand(1);
	app.set_version_flag("--version", "relicscan 0.1.0");
	bool verbose = false;
	app.add_flag("-v,--verbose", verbose, "log details on stderr");
	int exitCode = 0;
	addCommands(app, exitCode);
	app.parse_complete_callback([&] {
		relicscan::log::setLevel(verbose ? spdlog::level::debug : spdlog::level::warn);
	});
	try {
		app.parse(argc, argv);
	} catch (const CLI::ParseError &e) {
		if (e.get_exit_code() == 0)
			return app.exit(e);
		std::fprintf(stderr, "relicscan: %s\n", e.what());
		return 2;
	}
	return exitCode;
}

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

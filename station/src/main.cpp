#include <cstdio>

#include <CLI/CLI.hpp>

#include "relicscan/common/heap.h"
#include "relicscan/common/log.h"
#include "relicscan/station/commands.h"

int main(int argc, char **argv)
{
	relicscan::tuneHeapForLargeBuffers();
	CLI::App app{"relicscan: field scan station for archaeology"};
	app.require_subcommand(1);
	app.set_version_flag("--version", "relicscan 0.1.0");
	bool verbose = false;
	app.add_flag("-v,--verbose", verbose, "log details on stderr");

	int exitCode = 0;
	relicscan::station::addUnfoldCommand(app, exitCode);
	relicscan::station::addDemoCommand(app, exitCode);
	relicscan::station::addHwCheckCommand(app, exitCode);
	relicscan::station::addCalibrateCommand(app, exitCode);
	relicscan::station::addScanCommand(app, exitCode);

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

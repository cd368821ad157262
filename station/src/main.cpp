/* relicscan: one executable with subcommands. unfold and demo are linked in; the station's
 * commands (hw-check, calibrate, scan), which need the drivers, OpenCV's calibration and PCL,
 * live in the module librelicscan_station.so and are loaded only when one of them runs: the
 * dynamic loader's work for those libraries (51,000 relocations, ~40 ms) is not paid by unfold. */
#include <cstdio>

#include <CLI/CLI.hpp>

#include "relicscan/common/heap.h"
#include "relicscan/common/plugin.h"
#include "relicscan/station/cli_common.h"
#include "relicscan/station/commands.h"

namespace {

using relicscan::station::reportError;

/* A subcommand that hands the whole command line to the station module, which parses it again
 * (its own options and --help included). */
void addModuleCommand(CLI::App &app, const char *name, const char *summary, int argc, char **argv, int &exitCode)
{
	CLI::App *cmd = app.add_subcommand(name, summary);
	cmd->set_help_flag(); // the module's parser answers --help
	cmd->prefix_command();
	cmd->allow_extras();
	cmd->callback([argc, argv, &exitCode] {
		const relicscan::PluginSymbol entry = relicscan::pluginSymbol("station", "relicscanStationMain");
		if (!entry.address) {
			exitCode = reportError({relicscan::StatusCode::NotFound,
						"the station commands need their module: " + entry.error});
			return;
		}
		exitCode = reinterpret_cast<int (*)(int, char **)>(entry.address)(argc, argv);
	});
}

} // namespace

int main(int argc, char **argv)
{
	using namespace relicscan::station;
	relicscan::tuneHeapForLargeBuffers();
	return runApp(argc, argv, [&](CLI::App &app, int &exitCode) {
		addUnfoldCommand(app, exitCode);
		addDemoCommand(app, exitCode);
		addModuleCommand(app, "hw-check", kHwCheckSummary, argc, argv, exitCode);
		addModuleCommand(app, "calibrate", kCalibrateSummary, argc, argv, exitCode);
		addModuleCommand(app, "scan", kScanSummary, argc, argv, exitCode);
		addModuleCommand(app, "daemon", kDaemonSummary, argc, argv, exitCode);
		addModuleCommand(app, "token", kTokenSummary, argc, argv, exitCode);
		addModuleCommand(app, "export", kExportSummary, argc, argv, exitCode);
		addModuleCommand(app, "labels", kLabelsSummary, argc, argv, exitCode);
	});
}

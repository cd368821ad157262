/* librelicscan_station.so: the station's commands (hw-check, calibrate, scan), loaded by the
 * relicscan executable when one of them runs. It parses the same command line again. */
#include <CLI/CLI.hpp>

#include "relicscan/common/plugin.h"
#include "relicscan/station/commands.h"

RELICSCAN_PLUGIN_EXPORT int relicscanStationMain(int argc, char **argv)
{
	using namespace relicscan::station;
	return runApp(argc, argv, [](CLI::App &app, int &exitCode) {
		addHwCheckCommand(app, exitCode);
		addCalibrateCommand(app, exitCode);
		addScanCommand(app, exitCode);
		addDaemonCommand(app, exitCode);
		addTokenCommand(app, exitCode);
		addExportCommand(app, exitCode);
		addLabelsCommand(app, exitCode);
	});
}

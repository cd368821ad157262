#pragma once

#include <functional>

#include <CLI/CLI.hpp>

namespace relicscan::station {

/* What `relicscan --help` says of each subcommand. */
inline constexpr const char *kAppSummary = "relicscan: field scan station for archaeology";
inline constexpr const char *kUnfoldSummary = "unfold a point cloud of a relic into flat, metric images";
inline constexpr const char *kDemoSummary = "unfold a built-in decorated jar (a synthetic relic) into a folder";
inline constexpr const char *kHwCheckSummary = "list the station's hardware; --exercise moves it";
inline constexpr const char *kCalibrateSummary =
	"Calibrate camera, projector (and turntable axis) into one YAML file";
inline constexpr const char *kScanSummary = "Scan a relic: capture, reconstruct, merge and unfold";
inline constexpr const char *kDaemonSummary =
	"run the station: button, turntable, projector, camera, storage, HTTP API and web page";
inline constexpr const char *kTokenSummary = "print the station's API token (for curl and the web page)";
inline constexpr const char *kExportSummary = "export stored scans for an archive (--bagit: BagIt 1.0 packages)";
inline constexpr const char *kLabelsSummary = "print find labels: an SVG sheet of QR codes the station reads";

/* The whole command line: the top level (name, --version, -v) with the subcommands addCommands
 * registers; parses argv, runs the chosen one and returns the process exit code (2 for a bad
 * command line). The executable and the station module, which parses the same arguments again,
 * both run through it. */
int runApp(int argc, char **argv, const std::function<void(CLI::App &app, int &exitCode)> &addCommands);

/* Each subcommand registers itself on the app; its callback sets the process exit code. */
void addUnfoldCommand(CLI::App &app, int &exitCode);
void addDemoCommand(CLI::App &app, int &exitCode);
void addHwCheckCommand(CLI::App &app, int &exitCode);
void addCalibrateCommand(CLI::App &app, int &exitCode);
void addScanCommand(CLI::App &app, int &exitCode);
void addDaemonCommand(CLI::App &app, int &exitCode);
void addTokenCommand(CLI::App &app, int &exitCode);
void addExportCommand(CLI::App &app, int &exitCode);
void addLabelsCommand(CLI::App &app, int &exitCode);

} // namespace relicscan::station

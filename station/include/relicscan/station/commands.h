#pragma once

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

/* The top level of the command line (name, --version, -v), shared by the executable and the
 * station module, which parses the same arguments again. */
void configureApp(CLI::App &app, bool &verbose);

/* Parses argv and runs the chosen subcommand; returns the process exit code (2 for a bad
 * command line, else what the subcommand set in exitCode). */
int parseAndRun(CLI::App &app, int argc, char **argv, const bool &verbose, const int &exitCode);

/* Each subcommand registers itself on the app; its callback sets the process exit code. */
void addUnfoldCommand(CLI::App &app, int &exitCode);
void addDemoCommand(CLI::App &app, int &exitCode);
void addHwCheckCommand(CLI::App &app, int &exitCode);
void addCalibrateCommand(CLI::App &app, int &exitCode);
void addScanCommand(CLI::App &app, int &exitCode);

} // namespace relicscan::station

#pragma once

#include <CLI/CLI.hpp>

namespace relicscan::station {

/* Each subcommand registers itself on the app; its callback sets the process exit code. */
void addUnfoldCommand(CLI::App &app, int &exitCode);
void addDemoCommand(CLI::App &app, int &exitCode);
void addHwCheckCommand(CLI::App &app, int &exitCode);
void addCalibrateCommand(CLI::App &app, int &exitCode);
void addScanCommand(CLI::App &app, int &exitCode);

} // namespace relicscan::station

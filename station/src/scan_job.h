#pragma once

#include <chrono>
#include <filesystem>
#include <functional>
#include <string>

#include <nlohmann/json.hpp>

#include "relicscan/common/status.h"

namespace relicscan::station {

/* A one-button scan on the virtual rig: calibrate (unless a calibration is given), capture every
 * view, decode, triangulate, merge into the turntable frame, unfold, and write
 * outDir/<scan-id>/ atomically. */
struct SimScanOptions {
	std::filesystem::path scene;       // empty: the built-in decorated jar
	std::filesystem::path calibration; // empty: calibrate on the rig first
	std::filesystem::path outDir;
	std::string scanId;                // empty: "sim-<UTC time>"
	int views = 0;                     // 0: the scene's
	bool icp = false;
	double voxelMm = 0.25;
	bool unfold = true;
	/* Progress lines ("view 3/24 ..."), may be empty. */
	std::function<void(const std::string &stage, int done, int total)> progress;
};

struct SimScanResult {
	Status status;
	std::filesystem::path scanDir;
	nlohmann::json manifest;
};

SimScanResult runSimScan(const SimScanOptions &options);

/* Calibration on the virtual rig alone (relicscan calibrate --sim). */
struct SimCalibrateOptions {
	std::filesystem::path scene;
	std::filesystem::path output;
	std::function<void(const std::string &stage, int done, int total)> progress;
};
struct SimCalibrateResult {
	Status status;
	nlohmann::json summary;
};
SimCalibrateResult runSimCalibrate(const SimCalibrateOptions &options);

} // namespace relicscan::station

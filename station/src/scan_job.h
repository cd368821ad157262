#pragma once

#include <chrono>
#include <filesystem>
#include <functional>
#include <string>

#include <nlohmann/json.hpp>

#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/status.h"
#include "scan_session.h"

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
	bool reflectance = true; // ScanSessionOptions::reflectance (false: the white frame's colour)
	/* Exposure per relic (metered at view 0 and locked) and HDR bracketing; off: the sim camera
	 * keeps its own auto exposure, as a camera whose controls are not applied. */
	bool meterExposure = true;
	sl::HdrMode hdr = sl::HdrMode::Auto;
	/* Without metering: the exposure the sim camera is opened with ([camera] exposure_us), 0: its
	 * own auto exposure. */
	double cameraExposureUs = 0.0;
	/* Progress lines ("view 3/24 ..."), may be empty. */
	std::function<void(const std::string &stage, int done, int total)> progress;
};

struct SimScanResult {
	Status status;
	std::chrono::steady_clock::time_point lastFrame; // of the capture (the daemon's "after the last frame")
	std::filesystem::path scanDir;
	nlohmann::json manifest;
};

SimScanResult runSimScan(const SimScanOptions &options);

/* The part of a scan that drives the devices and writes the scan folder: every view through
 * runScanSession(), merge, cloud.ply, the unfold outputs, manifest.json; written into a staging
 * folder that becomes outDir/scanId/ at the end, or is removed when anything fails. */
struct DeviceScanOptions {
	std::filesystem::path outDir;
	std::string scanId;
	ScanSessionOptions session;   // views, camera format, decoding, per-view crop and voxels
	bool icp = false;
	bool unfold = true;
	bool keepCalibration = false; // calibration.yml in the scan folder
	nlohmann::json manifest;      // merged into the manifest (scene, calibration, earlier timings_ms)
	std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now(); // for timings_ms.total
	std::function<void(const std::string &stage, int done, int total)> progress;
	/* After the capture: "merging", "unfolding", "saving" as each starts. */
	std::function<void(const char *stage)> stage;
	int unfoldRows = 20, unfoldCols = 36;
	/* Write into this existing folder (the daemon's staging folder under .incoming/) and stop
	 * there: no manifest.json, no commit; the manifest comes back in the result. */
	std::filesystem::path folder;
};

/* staged: a staging folder the caller opened (and may have written to), else (and without
 * options.folder) one is opened here for outDir/scanId. */
SimScanResult runDeviceScan(const ScanDevices &devices, const sl::PatternSet &patterns,
			    const sl::Calibration &calibration, const DeviceScanOptions &options,
			    StagedDir *staged = nullptr);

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

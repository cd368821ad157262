#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <vector>

#include <Eigen/Core>

#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/calibrate_camera.h"
#include "relicscan/sl/procam_calibration.h"

namespace relicscan::sim {

/* Where the board's holder stands on the plate for one placement (see Subject). */
struct BoardPlacement {
	double tiltDeg = 0.0;
	Eigen::Vector2d offsetMm = Eigen::Vector2d::Zero(); // turntable frame at angle 0, +X towards the camera
	double yawDeg = 0.0;
};

/* Centred, upright and tilted back and forth; 55 mm to the left and right; 55 mm nearer the camera
 * tilted back and farther tilted forward. Turned by the turntable, the corners sweep the image and
 * about 110 mm of depth. */
std::vector<BoardPlacement> defaultBoardPlacements();

/* A calibration on the virtual rig through the same path as a real one: the board stands on the
 * turntable in a few placements and is turned to anglesDeg; each pose is rendered under the full
 * pattern set (with rows), decoded, observed, and the whole set calibrated with the turntable
 * axis. The placements spread the corners over the image and over depth (which pins the camera's
 * focal length and principal point, and with them the axis). */
struct SimCalibrationOptions {
	std::vector<BoardPlacement> placements = defaultBoardPlacements();
	std::vector<double> anglesDeg = {-50.0, -30.0, -10.0, 10.0, 30.0, 50.0};
	uint64_t seed = 7;
	std::function<void(int done, int total)> progress; // may be empty
	/* Set from another thread to stop between poses: the result is then an Internal status
	 * "calibration: cancelled on request" (what the station's isCancelled() recognises). */
	const std::atomic<bool> *cancel = nullptr;
};

/* The board of the scene as the calibration sees it. */
sl::BoardSpec simBoardSpec(const SceneConfig &scene);

sl::ProcamCalibrationResult calibrateSim(const VirtualRig &rig, const SimCalibrationOptions &options = {});

} // namespace relicscan::sim

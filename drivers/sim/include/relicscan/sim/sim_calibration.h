#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/calibrate_camera.h"
#include "relicscan/sl/procam_calibration.h"

namespace relicscan::sim {

/* A calibration on the virtual rig through the same path as a real one: the board stands on the
 * turntable in a few placements (tilted back by tiltsDeg) and is turned to anglesDeg; each pose is
 * rendered under the full pattern set (with rows), decoded, observed, and the whole set calibrated
 * with the turntable axis. */
struct SimCalibrationOptions {
	std::vector<double> tiltsDeg = {-25.0, 0.0, 25.0};
	std::vector<double> anglesDeg = {-50.0, -30.0, -10.0, 10.0, 30.0, 50.0};
	uint64_t seed = 7;
	std::function<void(int done, int total)> progress; // may be empty
};

/* The board of the scene as the calibration sees it. */
sl::BoardSpec simBoardSpec(const SceneConfig &scene);

sl::ProcamCalibrationResult calibrateSim(const VirtualRig &rig, const SimCalibrationOptions &options = {});

} // namespace relicscan::sim

#pragma once

#include <vector>

#include "relicscan/common/status.h"
#include "relicscan/sl/calibrate_projector.h"
#include "relicscan/sl/calibration.h"

namespace relicscan::sl {

struct ProcamCalibrationOptions {
	bool estimateAxis = false; // needs observations with turntable angles and placements
};

struct ProcamCalibrationResult {
	Status status;
	Calibration calibration;
	size_t posesUsed = 0;      // boards found
	size_t projectorPoints = 0;
	double axisRmsMm = 0.0; // corners of the independently fitted board poses against turns about one axis
};

/* Camera from the corners, projector by the plane-based method, the turntable axis from the
 * board poses when asked. observations: one per board pose (see observeBoard()). */
ProcamCalibrationResult calibrateProcam(const std::vector<BoardObservation> &observations, const BoardSpec &board,
					int cameraWidth, int cameraHeight, int projectorWidth, int projectorHeight,
					const ProcamCalibrationOptions &options = {});

} // namespace relicscan::sl

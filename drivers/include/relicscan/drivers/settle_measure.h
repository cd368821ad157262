#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "relicscan/drivers/camera.h"
#include "relicscan/drivers/turntable.h"

namespace relicscan::drivers
{

/*
 * How long the plate (and what stands on it) rings after a move, from what the camera sees: one
 * move, then every frame for windowNs after its last step, each compared with the window's last
 * frame (the plate still, at its new angle) by the mean absolute difference of its pixels. The
 * plate counts as settled from the first frame after which no frame differs by more than the
 * threshold: the larger of minLevel and noiseFactor times the floor (the largest difference in the
 * window's last quarter, where the plate is still: the camera's noise). settleNs is that frame's
 * exposure start after the move's end: the plate was still ringing at the frame before it, so the
 * truth lies within a frame period before settleNs (the safe side for [turntable] settle_ms).
 *
 * The table must be enabled and the camera streaming with a fixed exposure, aimed at the plate
 * with something textured on it (the calibration board). The window must outlast the ring: a
 * floor above half the peak is -EAGAIN ("did not settle within the window").
 */
struct SettleOptions {
	double moveRad = 0.2617993877991494; // 15 degrees: a view's step of a 24-view scan
	int64_t windowNs = 1'500'000'000;
	int64_t grabTimeoutNs = 2'000'000'000;
	double minLevel = 1.0; // grey levels: differences below this are still
	double noiseFactor = 3.0; // times the floor
};

struct SettleResult {
	int status = 0; // 0, or a negative errno
	std::string message; // why not, in one line
	int64_t settleNs = 0; // after the move's last step
	double peakDiff = 0.0;
	double floorDiff = 0.0;
	double threshold = 0.0;
	std::vector<std::pair<int64_t, double>>
	    diffs; // per frame: exposure start after the move, difference
};

SettleResult measureSettleTime(Turntable &table, Camera &camera, const SettleOptions &options = {});

} // namespace relicscan::drivers

#pragma once

#include <vector>

#include <Eigen/Core>

#include "relicscan/common/status.h"
#include "relicscan/sl/calibrate_camera.h"
#include "relicscan/sl/camera_model.h"
#include "relicscan/sl/decode.h"
#include "relicscan/sl/image.h"

namespace relicscan::sl {

/* What one board pose gives: its corners in the camera image and, for camera pixels on the
 * board's squares, the decoded projector pixel. Small, so that a whole calibration's poses can be
 * kept without their frames. */
struct BoardObservation {
	std::vector<Eigen::Vector2f> corners;         // empty if the board was not found
	std::vector<Eigen::Vector2f> cameraPixels;    // samples on the board
	std::vector<Eigen::Vector2f> projectorPixels; // their decoded projector (column, row)
	double turntableRad = 0.0;
	int placement = -1; // boards in one placement on the turntable share one board frame; -1: none
};

struct ObserveOptions {
	int maxSamples = 1500; // per pose, spread evenly over the board
};

/* Corners from the white frame, then decoded samples inside the board's squares (the decoded
 * view must have rows). */
BoardObservation observeBoard(const Image &white, const DecodeResult &decoded, const BoardSpec &board,
			      const ObserveOptions &options = {});

struct ProjectorCalibrationResult {
	Status status;
	CameraModel projector;
	Pose projectorFromCamera;
	double rmsProjector = 0.0; // px, projector calibration
	double rmsStereo = 0.0;    // px, camera + projector with the extrinsics
	size_t points = 0;
};

/* The plane-based method: each pose's board plane comes from the calibrated camera's pose of the
 * board; a sample's camera ray meets that plane in a board point, which the decoding says the
 * projector saw at its projector pixel. These (board point, projector pixel) pairs calibrate the
 * projector as a camera (Zhang), and stereo calibration with the camera intrinsics fixed gives
 * R, T. */
ProjectorCalibrationResult calibrateProjectorFromPlanes(const CameraModel &camera,
							const std::vector<Pose> &cameraFromBoard,
							const std::vector<const BoardObservation *> &observations,
							int projectorWidth, int projectorHeight);

} // namespace relicscan::sl

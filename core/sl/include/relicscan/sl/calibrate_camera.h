#pragma once

#include <vector>

#include <Eigen/Core>

#include "relicscan/common/status.h"
#include "relicscan/sl/camera_model.h"
#include "relicscan/sl/image.h"

namespace relicscan::sl {

/* A printed checkerboard: inner corners cols x rows, squares of squareMm. liftMm: when it stands
 * on the turntable in its holder, the height of its lowest row of inner corners above the plate
 * (used to put the turntable origin on the plate's surface). */
struct BoardSpec {
	int cols = 9;
	int rows = 7;
	double squareMm = 10.0;
	double liftMm = 0.0;

	/* Inner corners in the board frame (z = 0), row by row. */
	std::vector<Eigen::Vector3d> corners() const;
};

/* Inner corners in a grey image, sub-pixel, ordered row by row with the first corner the one
 * nearer the image's top-left (so that one board keeps one frame across turntable angles).
 * Empty when the board is not found. */
std::vector<Eigen::Vector2f> findBoardCorners(const Image &grey, const BoardSpec &board);

struct CameraCalibrationResult {
	Status status;
	CameraModel camera;
	double rms = 0.0;                  // px
	std::vector<Pose> cameraFromBoard; // per view given
};

/* Zhang's method (cv::calibrateCamera, five distortion terms). */
CameraCalibrationResult calibrateCameraFromCorners(const std::vector<std::vector<Eigen::Vector2f>> &corners,
						   const BoardSpec &board, int width, int height);

} // namespace relicscan::sl

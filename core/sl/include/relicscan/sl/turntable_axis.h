#pragma once

#include <vector>

#include <Eigen/Core>

#include "relicscan/common/status.h"
#include "relicscan/sl/calibrate_camera.h"
#include "relicscan/sl/camera_model.h"

namespace relicscan::sl {

/* One board pose on the turntable: the camera's pose of the board, the turntable angle, and the
 * placement (poses of one placement show the same board in the same place on the plate, turned). */
struct AxisObservation {
	Pose cameraFromBoard;
	double turntableRad = 0.0;
	int placement = 0;
};

struct TurntableAxisResult {
	Status status;
	Eigen::Vector3d point = Eigen::Vector3d::Zero();     // camera frame, on the plate's surface
	Eigen::Vector3d direction = Eigen::Vector3d::UnitZ(); // camera frame, up (turntable angles count
							      // counter-clockwise seen from above)
	double rmsMm = 0.0; // residual of the board corners against the fitted rotation
};

/* Direction: least squares over every pair of poses in a placement of the rotation vectors of
 * their relative rotations against the known angle differences. Centre: linear least squares of
 * (I - Rot(a, dtheta)) c = X_j - Rot(a, dtheta) X_i over every pair and every corner. The point
 * is moved along the axis to the plate: board.liftMm below the lowest row of corners. */
TurntableAxisResult estimateTurntableAxis(const std::vector<AxisObservation> &observations, const BoardSpec &board);

struct TurntableRefinementResult {
	Status status;
	CameraModel camera;
	TurntableAxisResult axis;
	std::vector<Pose> cameraFromBoard; // per observation, from the turntable model
	double rmsPx = 0.0;
};

/* Bundle adjustment with the turntable as a constraint: the camera's intrinsics (fx fy cx cy and
 * five distortion terms), the axis (direction, point) and one board pose per placement at angle 0
 * are refined together so that the board turned by the known angles about the axis reprojects
 * onto the detected corners (Levenberg-Marquardt). Poses of one placement then share 6 unknowns
 * instead of 6 each, which pins the focal length and principal point far better than
 * independent poses. corners[i] belongs to observations[i]. */
TurntableRefinementResult refineWithTurntable(const CameraModel &camera, const std::vector<AxisObservation> &observations,
					      const std::vector<std::vector<Eigen::Vector2f>> &corners,
					      const TurntableAxisResult &axis, const BoardSpec &board);

} // namespace relicscan::sl

#pragma once

#include <filesystem>

#include <Eigen/Core>

#include "relicscan/common/status.h"
#include "relicscan/sl/camera_model.h"

namespace relicscan::sl {

/* A camera-projector(-turntable) calibration, as stored in one OpenCV FileStorage YAML file with
 * the keys camera_matrix, camera_distortion, camera_size, projector_matrix, projector_distortion,
 * projector_size, R, T (projector from camera: x_p = R x_c + T), turntable_axis_point,
 * turntable_axis_direction (camera frame; the point on the plate's surface, the direction up),
 * rms_camera, rms_projector, rms_stereo, white_balance (per-channel gains, RGB, measured on the
 * board's white; 1 1 1 when absent, as in files written before it). Lengths in millimetres. */
struct Calibration {
	CameraModel camera;
	CameraModel projector;
	Pose projectorFromCamera;
	bool hasAxis = false;
	Eigen::Vector3d axisPoint = Eigen::Vector3d::Zero();
	Eigen::Vector3d axisDirection = Eigen::Vector3d::UnitZ();
	double rmsCamera = 0.0, rmsProjector = 0.0, rmsStereo = 0.0;
	/* The colour's per-channel gains (sl/reflectance.h: measureWhiteBalance on the board's white). */
	Eigen::Vector3d whiteBalance = Eigen::Vector3d::Ones();

	/* The turntable frame at turntable angle 0 from the camera frame: Z = axis (up), origin on
	 * the axis at the plate, X towards the camera (perpendicular to the axis). */
	Pose turntableFromCamera() const;
};

Status writeCalibration(const std::filesystem::path &path, const Calibration &calibration);

struct CalibrationReadResult {
	Status status;
	Calibration calibration;
};
CalibrationReadResult readCalibration(const std::filesystem::path &path);

} // namespace relicscan::sl

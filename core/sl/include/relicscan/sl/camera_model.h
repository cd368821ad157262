#pragma once

#include <array>

#include <Eigen/Core>

namespace relicscan::sl {

/* A pinhole camera (or projector, which is a camera run backwards) with OpenCV's five-coefficient
 * distortion (k1, k2, p1, p2, k3). Pixel coordinates follow OpenCV: the centre of pixel (0, 0)
 * is at (0, 0). */
struct CameraModel {
	int width = 0;
	int height = 0;
	double fx = 0, fy = 0, cx = 0, cy = 0;
	std::array<double, 5> dist{}; // k1 k2 p1 p2 k3

	/* Normalised undistorted (x/z, y/z) -> distorted normalised coordinates. */
	Eigen::Vector2d distortNormalized(const Eigen::Vector2d &xn) const;
	/* Inverse of distortNormalized, by Newton iterations (exact to ~1e-12 inside the image). */
	Eigen::Vector2d undistortNormalized(const Eigen::Vector2d &xd) const;

	/* A point in this camera's frame -> pixel (with distortion). z must be > 0. */
	Eigen::Vector2d project(const Eigen::Vector3d &p) const;
	/* Pixel -> undistorted normalised coordinates (the ray is (x, y, 1)). */
	Eigen::Vector2d pixelToNormalized(const Eigen::Vector2d &pixel) const;
	/* Pixel -> unit ray direction in this camera's frame. */
	Eigen::Vector3d pixelRay(const Eigen::Vector2d &pixel) const;

	bool contains(const Eigen::Vector2d &pixel, double margin = 0.0) const
	{
		return pixel.x() >= -0.5 + margin && pixel.y() >= -0.5 + margin &&
		       pixel.x() <= width - 0.5 - margin && pixel.y() <= height - 0.5 - margin;
	}
};

/* A rigid transform x' = R x + t. */
struct Pose {
	Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
	Eigen::Vector3d t = Eigen::Vector3d::Zero();

	Eigen::Vector3d apply(const Eigen::Vector3d &x) const { return R * x + t; }
	Pose inverse() const { return {R.transpose(), -R.transpose() * t}; }
	Pose operator*(const Pose &o) const { return {R * o.R, R * o.t + t}; }
};

/* Rotation by angleRad about a unit axis (right-handed). */
Eigen::Matrix3d axisAngle(const Eigen::Vector3d &axis, double angleRad);

} // namespace relicscan::sl

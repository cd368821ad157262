#pragma once

#include <vector>

#include <Eigen/Core>

#include "relicscan/common/status.h"

namespace relicscan::unfold {

enum class AxisMode {
	Auto,   // estimate the symmetry axis
	GivenZ, // the Z axis through the origin, as it is (a station scan is in that frame)
	Given,  // the point and direction in AxisOptions
};

struct AxisOptions {
	AxisMode mode = AxisMode::Auto;
	Eigen::Vector3d point = Eigen::Vector3d::Zero();
	Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
	size_t samplePoints = 8000;   // points used by the estimation
	double maxScatter = 0.06;      // fail when the radial scatter exceeds this fraction of the radius
};

struct AxisResult {
	Status status;
	Eigen::Vector3d origin = Eigen::Vector3d::Zero(); // on the axis, level with the lowest point
	Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
	/* Robust radial scatter about the axis (1.4826 MAD of the radius within height slices),
	 * relative to the mean radius; 0 for a perfect surface of revolution. */
	double scatter = 0.0;
	double quality = 0.0;   // 1 - scatter / maxScatter, clamped to [0, 1]
	double meanRadius = 0.0;
	int slicesUsed = 0;
};

/* Finds (or checks) the axis of a relic of revolution. Auto: starts from each principal axis,
 * refines by fitting circles to height slices and a line through their centres, and keeps the
 * best; the direction points the way the input's +Z does. The origin is moved along the axis to
 * the level of the lowest point. */
AxisResult estimateAxis(const std::vector<Eigen::Vector3f> &points, const AxisOptions &options = {});

/* Robust circle fit in the plane (algebraic start, geometric Gauss-Newton with Huber weights). */
struct CircleFit {
	bool ok = false;
	Eigen::Vector2d centre = Eigen::Vector2d::Zero();
	double radius = 0.0;
	double scatter = 0.0; // 1.4826 MAD of the radial residuals
};
CircleFit fitCircle(const std::vector<Eigen::Vector2d> &points);

/* A rotation whose third row is direction and whose first row is the input X made orthogonal
 * to it (Y if X is parallel): aligned = R * (p - origin). */
Eigen::Matrix3d alignedFrame(const Eigen::Vector3d &direction);

} // namespace relicscan::unfold
